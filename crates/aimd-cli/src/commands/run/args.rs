//! The arguments of `aimd-cli run`.

use crate::format::Format;
use crate::out_dir::default_out_dir;
use clap::Args;
use std::path::PathBuf;

// The subcommand's help is the doc comment of `Command::Run`.
#[derive(Args, Debug, Clone)]
pub(crate) struct RunArgs {
    /// The scenario file (TOML).
    pub(crate) scenario: PathBuf,
    /// Output directory [default: out/<scenario file stem>].
    #[arg(long, short)]
    pub(crate) out: Option<PathBuf>,
    /// Override the number of steps of every run.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    pub(crate) steps: Option<u64>,
    /// Override the seed of every run (S-AIMD's draws; the agents' seed is the file's).
    #[arg(long)]
    pub(crate) seed: Option<u64>,
    /// Worker threads per run [default: all cores].
    #[arg(long, short = 'j', value_parser = clap::value_parser!(u64).range(1..=4096))]
    pub(crate) threads: Option<u64>,
    /// Do not compute the reference optimum (no distance metrics), whatever the file says.
    #[arg(long)]
    pub(crate) no_optimum: bool,
    /// Format of the tables (agents, timeseries, traces, sweep).
    #[arg(long, value_enum, default_value_t = Format::Csv)]
    pub(crate) format: Format,
    /// Print the summary as JSON on standard output instead of a table.
    #[arg(long)]
    pub(crate) json: bool,
    /// No progress and no table (`--json` still prints its document).
    #[arg(long, short)]
    pub(crate) quiet: bool,
    /// Memory the run may take: bytes or a number with K, M, G, T (powers of 1024), e.g.
    /// 512M, 8G [default: the memory available on this machine].
    #[arg(long, value_name = "SIZE")]
    pub(crate) max_memory: Option<String>,
    /// A fingerprint of the command line (a sharded job checks that every rank has the same).
    #[arg(skip)]
    pub(crate) argv: u64,
}

impl RunArgs {
    /// `--threads`, as a count.
    pub(crate) fn threads(&self) -> Option<usize> {
        self.threads.map(|t| t as usize)
    }

    /// `--out`, or where a run writes by default.
    pub(crate) fn out_dir(&self) -> PathBuf {
        self.out.clone().unwrap_or_else(|| default_out_dir(&self.scenario))
    }
}
