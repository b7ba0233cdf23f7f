//! One module per subcommand of `aimd-cli`, and the list of them the parser reads.

pub(crate) mod init;
pub(crate) mod optimum;
pub(crate) mod run;
pub(crate) mod validate;

use crate::cluster::Cluster;
use crate::failure::Failure;
use crate::help::FORMAT_HELP;
use aimd_core::MemoryLimit;
use clap::Subcommand;

/// The subcommands, in the order `--help` lists them.
#[derive(Subcommand, Debug)]
pub(crate) enum Command {
    /// Run every run of a scenario, write the results and print a summary table.
    #[command(after_long_help = FORMAT_HELP)]
    Run(run::RunArgs),
    /// Compute the reference optimum alone and print its prices per resource.
    Optimum(optimum::OptimumArgs),
    /// Check everything `run` would check, run nothing.
    Validate(validate::ValidateArgs),
    #[cfg(feature = "live")]
    #[command(flatten)]
    Live(crate::live::LiveCommand),
    /// Write a commented example scenario (the paper's experiment) to start from.
    Init(init::InitArgs),
}

/// Carries out one parsed command (`argv`: the command line's fingerprint).
pub(crate) fn execute(command: Command, cluster: Option<&Cluster>, argv: u64) -> Result<(), Failure> {
    match command {
        Command::Run(args) => {
            let args = run::RunArgs { argv, ..args };
            with_limit(args.max_memory.as_deref(), || run::run(&args, cluster))
        }
        Command::Optimum(args) => optimum::optimum(&args),
        Command::Validate(args) => with_limit(args.max_memory.as_deref(), || validate::validate(&args.scenario)),
        Command::Init(args) => init::init(&args.file, args.force),
        #[cfg(feature = "live")]
        Command::Live(c) => crate::live::execute(c),
    }
}

/// Runs `f` under the memory limit `--max-memory` gives (default: the machine's available memory).
fn with_limit(max_memory: Option<&str>, f: impl FnOnce() -> Result<(), Failure>) -> Result<(), Failure> {
    match max_memory {
        None => f(),
        Some(text) => MemoryLimit::parse("--max-memory", text)
            .map_err(Failure::from_core)?
            .scope(f),
    }
}
