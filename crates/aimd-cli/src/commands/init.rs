//! `aimd-cli init`: the example scenario (the paper's experiment), to start from.

use crate::failure::Failure;
use crate::staged;
use aimd_core::example_scenario;
use clap::Args;
use std::path::{Path, PathBuf};

// The subcommand's help is the doc comment of `Command::Init`.
#[derive(Args, Debug)]
pub(crate) struct InitArgs {
    /// Where to write it (`-` for standard output).
    #[arg(default_value = "scenario.toml")]
    pub(crate) file: PathBuf,
    /// Overwrite an existing file.
    #[arg(long)]
    pub(crate) force: bool,
}

/// Writes the example scenario to `file` (`-`: standard output), refusing to overwrite an
/// existing file unless `force`.
pub(crate) fn init(file: &Path, force: bool) -> Result<(), Failure> {
    if file.as_os_str() == "-" {
        print!("{}", example_scenario());
        return Ok(());
    }
    if file.exists() && !force {
        return Err(Failure::Input(format!(
            "{} already exists (pass --force to overwrite)",
            file.display()
        )));
    }
    // The error names the file.
    staged::write_atomic(file, |w| w.write_all(example_scenario().as_bytes()))
        .map_err(|e| Failure::Input(format!("cannot write {e}")))?;
    eprintln!(
        "wrote {}: edit it, check it with `aimd-cli validate {0}`, run it with `aimd-cli run {0}`",
        file.display()
    );
    Ok(())
}
