//! How a command ends other than in success, and the exit status each way of ending has.

use crate::signals;
use aimd_core::AimdError;
use std::io::Write;

/// How a command ended, other than success.
#[derive(Debug)]
pub(crate) enum Failure {
    /// Bad input: exit status 2.
    Input(String),
    /// A failure during a run: exit status 1.
    Run(String),
    /// Stopped by SIGINT (Ctrl-C), SIGTERM or SIGHUP: exit status 128 + the signal's number.
    Interrupted,
    /// A sharded job stopped because another rank failed, which reported it: this exit
    /// status, no message.
    Quiet(u8),
}

impl Failure {
    /// The exit status.
    pub(crate) fn status(&self) -> u8 {
        match self {
            Failure::Input(_) => 2,
            Failure::Run(_) => 1,
            Failure::Interrupted => signals::interrupted_status(),
            Failure::Quiet(s) => *s,
        }
    }

    /// The failure as one rank of `size` reports it.
    pub(crate) fn on_rank(self, rank: usize, size: usize) -> Self {
        match self {
            Failure::Input(m) => Failure::Input(format!("rank {rank} of {size}: {m}")),
            Failure::Run(m) => Failure::Run(format!("rank {rank} of {size}: {m}")),
            other => other,
        }
    }

    /// A core error: bad input or a failure during a run, as the core classes it.
    pub(crate) fn from_core(e: AimdError) -> Self {
        if e.is_input_error() {
            Failure::Input(e.to_string())
        } else {
            Failure::Run(e.to_string())
        }
    }
}

/// Writes one line to stderr in one write, so that the lines of the ranks of a sharded job
/// (their stderr merged by `mpirun`) do not interleave.
pub(crate) fn error_line(line: &str) {
    let _ = std::io::stderr().write_all(format!("{line}\n").as_bytes());
}
