//! The command line inside the Python package: the console script `aimd` and `python -m aimd`
//! (`aimd/__main__.py`) call [`_cli_main`], which runs the same `aimd_cli::main_from_args` as
//! the `aimd-cli` executable, so commands, messages and exit statuses are the same.

use pyo3::prelude::*;
use std::ffi::OsString;
use std::sync::Once;

/// Runs the aimd-cli command line on `argv` (program name first) and returns its exit status
/// (0, 1, 2, or 128 + a signal's number: 130 SIGINT, 143 SIGTERM, 129 SIGHUP). Meant for a
/// process that runs the command line and then exits: it installs aimd-cli's panic hook, a
/// handler of SIGXFSZ (a write beyond the file-size limit fails instead), and, for `run`, its
/// handler of SIGINT, SIGTERM and SIGHUP in place of Python's and one of SIGQUIT, SIGUSR1,
/// SIGUSR2, SIGALRM and SIGXCPU that removes the temporary files being written before the
/// signal ends the process.
#[pyfunction]
pub fn _cli_main(py: Python<'_>, argv: Vec<OsString>) -> u8 {
    static HOOK: Once = Once::new();
    HOOK.call_once(aimd_cli::install_panic_hook);
    // Detached: a long run does not hold the interpreter, and Ctrl-C reaches aimd-cli's handler.
    py.detach(|| aimd_cli::main_from_args(argv))
}
