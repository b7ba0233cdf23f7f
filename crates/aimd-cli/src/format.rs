//! The format of the output tables (`--format`), and what a build without one of them says.

use crate::failure::Failure;
use clap::ValueEnum;

/// Format of the output tables.
#[derive(Copy, Clone, Debug, PartialEq, ValueEnum)]
pub enum Format {
    /// Comma-separated values.
    Csv,
    /// Apache Parquet (typed columns, snappy-compressed), read by pandas, polars, pyarrow.
    Parquet,
}

impl Format {
    /// The file extension.
    pub fn ext(self) -> &'static str {
        match self {
            Format::Csv => "csv",
            Format::Parquet => "parquet",
        }
    }

    /// Whether this build writes the format: Parquet needs the `parquet` cargo feature
    /// (arrow and parquet are most of a fresh build's time, so the default build leaves them
    /// out; the Python wheel and `cargo install aimd-cli --features parquet` have them).
    pub fn built(self) -> bool {
        self == Format::Csv || cfg!(feature = "parquet")
    }

    /// Bad input (exit status 2) when this build does not write the format, before any run.
    pub(crate) fn check_built(self) -> Result<(), Failure> {
        if self.built() {
            return Ok(());
        }
        Err(Failure::Input(format!(
            "--format {}: this aimd-cli was built without Parquet output (the `parquet` cargo feature); \
             rebuild it with `cargo build --release -p aimd-cli --features parquet` (or `cargo install \
             aimd-cli --features parquet`), or use --format csv",
            self.ext()
        )))
    }
}

/// What a table writer of a format that this build lacks returns (the run's arguments are
/// checked first, so a run never gets here).
#[cfg(not(feature = "parquet"))]
pub(crate) fn not_built(format: Format) -> std::io::Error {
    std::io::Error::new(
        std::io::ErrorKind::Unsupported,
        format!("this aimd-cli was built without {} output", format.ext()),
    )
}
