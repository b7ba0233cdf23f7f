//! The entry points of the command line: parse the arguments, carry out the command, turn
//! how it ended into an exit status.

use crate::cli::{Cli, parser};
use crate::cluster::{self, Cluster};
use crate::commands::{self, Command};
use crate::failure::{Failure, error_line};
use crate::signals;
use clap::FromArgMatches;
use std::ffi::OsString;
use std::io::Write;

/// Installs the panic hook of the command line: a panic is reported as an internal error
/// (the exit status is then 1, see [`main_from_args`]). Call it once, from a process that
/// runs the command line and nothing else.
pub fn install_panic_hook() {
    std::panic::set_hook(Box::new(|info| {
        eprintln!("aimd-cli: internal error: {info}\nThis is a bug; please report it with the scenario file.");
    }));
}

/// Runs the command line on `args` (the program name first, as in `std::env::args_os`) and
/// returns the exit status: 0 success (also `--help` and `--version`), 1 a failure during a
/// run, 2 bad input or bad arguments, 128 + the signal's number when stopped by SIGINT (130),
/// SIGTERM (143) or SIGHUP (129). Never panics: a panic inside a command is caught and
/// reported as status 1. Installs the handler of those signals for `run`.
pub fn main_from_args<I, T>(args: I) -> u8
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let status = dispatch(args, None);
    // Whoever embeds this (the Python console script) may not flush Rust's stdout at exit.
    let _ = std::io::stdout().flush();
    status
}

/// [`main_from_args`] as one rank of a sharded job (the `aimd-mpi` binary): `run` runs this
/// rank's shard of every run and rank 0 writes the results, byte for byte what `aimd-cli run`
/// writes (wall times aside); the other commands are refused (use `aimd-cli`). Every rank of
/// the job must call it with the same arguments; a rank that fails before the others (bad
/// arguments, a scenario file it cannot read, its memory limit) makes all of them stop with
/// a non-zero status, rank 0 naming the failing ranks.
pub fn main_sharded<I, T>(args: I, cluster: Cluster) -> u8
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    signals::set_program(format!("aimd-mpi: rank {} of {}", cluster.rank, cluster.size));
    let status = dispatch(args, Some(&cluster));
    let _ = std::io::stdout().flush();
    status
}

fn dispatch<I, T>(args: I, cluster: Option<&Cluster>) -> u8
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    // Before anything is written: a file-size limit is then an error that names the file.
    signals::catch_file_size_signal();
    let args: Vec<OsString> = args.into_iter().map(Into::into).collect();
    let parsed = parser(cluster)
        .try_get_matches_from(&args)
        .and_then(|m| Cli::from_arg_matches(&m));
    if let Some(c) = cluster
        && let Some(status) = agree_on_arguments(c, &parsed)
    {
        return status;
    }
    let cli = match parsed {
        Ok(cli) => cli,
        Err(e) => {
            // Help and version go to stdout with status 0, usage errors to stderr with 2.
            let _ = e.print();
            return u8::try_from(e.exit_code()).unwrap_or(2);
        }
    };
    let argv: Vec<&[u8]> = args.iter().skip(1).map(|a| a.as_encoded_bytes()).collect();
    let argv = cluster::fingerprint(&argv);
    let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(move || {
        commands::execute(cli.command, cluster, argv)
    }));
    match outcome {
        Ok(Ok(())) => 0,
        Ok(Err(Failure::Input(msg))) => {
            error_line(&format!("error: {msg}"));
            2
        }
        Ok(Err(Failure::Run(msg))) => {
            error_line(&format!("error: {msg}"));
            1
        }
        Ok(Err(Failure::Interrupted)) => signals::interrupted_status(),
        Ok(Err(Failure::Quiet(status))) => status,
        Err(_) => 1,
    }
}

/// Every rank of a sharded job parses; all go on only if all parsed them (whether all have
/// the same arguments is checked with the scenario, so that a file one rank cannot read is
/// named as such). Returns the exit status of a rank that stops here.
fn agree_on_arguments(c: &Cluster, parsed: &Result<Cli, clap::Error>) -> Option<u8> {
    let verdict = match parsed {
        Ok(Cli {
            command: Command::Run(_),
        }) => Ok(()),
        Ok(_) => Err(Failure::Input(
            "aimd-mpi runs `run` only; use aimd-cli for optimum, validate and init".into(),
        )),
        // Help and version: rank 0 prints them.
        Err(e) if e.exit_code() == 0 => Ok(()),
        Err(e) => {
            let text = e.render().to_string();
            Err(Failure::Input(
                text.trim_start_matches("error: ").trim_end().to_string(),
            ))
        }
    };
    match c.agree("reading the arguments", verdict, 0) {
        Ok(()) if parsed.is_err() && !c.is_root() => Some(0),
        Ok(()) => None,
        Err(Failure::Input(m) | Failure::Run(m)) => {
            error_line(&format!("error: {m}"));
            Some(2)
        }
        Err(other) => Some(other.status()),
    }
}
