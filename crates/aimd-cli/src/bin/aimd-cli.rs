//! The `aimd-cli` executable: the command line of the `aimd_cli` library.

use std::process::ExitCode;

fn main() -> ExitCode {
    aimd_cli::install_panic_hook();
    ExitCode::from(aimd_cli::main_from_args(std::env::args_os()))
}
