//! The parser of the command line: `aimd-cli`'s, or `aimd-mpi`'s for a sharded job.

use crate::cluster::Cluster;
use crate::commands::Command;
use crate::help::FORMAT_HELP;
use clap::{CommandFactory, Parser};

/// Distributed multi-resource allocation by AIMD: TOML scenarios in, CSV and JSON out.
#[derive(Parser, Debug)]
#[command(
    name = "aimd-cli",
    version,
    about,
    long_about = "Distributed multi-resource allocation by additive increase, multiplicative decrease \
                  (D-AIMD, S-AIMD, classic AIMD; Alam, Shorten, Wirth, Yu 2018).\n\n\
                  Start with `aimd-cli init scenario.toml`, edit it, check it with `aimd-cli validate`, \
                  then `aimd-cli run scenario.toml`.",
    after_help = "See `aimd-cli --help` for the scenario format, the output layout and exit statuses.",
    after_long_help = FORMAT_HELP
)]
pub(crate) struct Cli {
    #[command(subcommand)]
    pub(crate) command: Command,
}

/// The parser: `aimd-cli`'s, named and described as `aimd-mpi` for a sharded job.
pub(crate) fn parser(cluster: Option<&Cluster>) -> clap::Command {
    match cluster {
        None => Cli::command(),
        Some(_) => Cli::command()
            .name("aimd-mpi")
            .bin_name("aimd-mpi")
            .about("aimd-cli's `run` sharded over MPI ranks: mpirun -np N aimd-mpi run scenario.toml --out DIR")
            .long_about(
                "aimd-cli's `run` sharded over MPI ranks, bit-identical to `aimd-cli run` on any number of \
                 ranks (wall times aside): mpirun -np N aimd-mpi run scenario.toml --out DIR. The same \
                 arguments, scenario format and output layout as `aimd-cli run` (below); rank 0 writes the \
                 results. See docs/scale-out.md.",
            ),
    }
}
