//! `aimd-cli`: TOML scenarios in, CSV and JSON out.
//!
//! Commands: `run`, `optimum`, `validate`, `init` (and `keygen`, `serve`, `agents` with the
//! `live` feature). The scenario format and the output layout are documented in
//! `docs/cli.md` and in `aimd-cli --help`.
//!
//! Layout: `entry` parses (`cli`, `help`) and hands the command to `commands`, one module
//! per subcommand (`live/` holds the live ones); the subcommands share the pieces below
//! them: `failure` (how a command ends, exit statuses), `format` (`--format`), `load`
//! (reading a scenario file), `out_dir` (output directories), `run_dir`, `output`,
//! `parquet_out`, `summary` and `staged` (the files a run writes, written whole), `table`
//! and `progress` (what a run prints), `signals` (Ctrl-C and the other signals), `cluster`
//! (a rank of a sharded job).
//! Nothing below `commands` imports it.
//!
//! A library as well as a binary so that one entry point, [`main_from_args`], serves both the
//! `aimd-cli` executable and the Python package's console script (`aimd`, `python -m aimd`):
//! the same parser, commands, messages and exit statuses from the same code.

mod cli;
mod cluster;
mod commands;
mod entry;
mod failure;
mod format;
mod help;
#[cfg(feature = "live")]
mod live;
mod load;
mod out_dir;
mod output;
#[cfg(feature = "parquet")]
mod parquet_out;
mod progress;
mod run_dir;
mod signals;
mod staged;
mod summary;
mod table;

pub use cluster::{Cluster, MAX_CONIC_AGENTS};
pub use entry::{install_panic_hook, main_from_args, main_sharded};
pub use format::Format;

// The names the live commands take from the crate root.
#[cfg(feature = "live")]
use {
    failure::{Failure, error_line},
    load::load,
    out_dir::create_out_dir,
    run_dir::{Tables, write_run},
};
