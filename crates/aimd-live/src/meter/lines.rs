//! The line protocol every command meter speaks: started once by `sh -c`, asked for step `k`
//! by the line `k` on its standard input, answering one line of `m` numbers on its standard
//! output (separated by spaces, tabs or commas), one per resource in the scenario's order.
//! What the numbers mean and which are allowed is the caller's ([`Bound`]).

use super::MeterError;
use std::io::{BufRead, BufReader, Read, Write};
use std::process::{Child, ChildStdin, Stdio};
use std::sync::mpsc::{Receiver, RecvTimeoutError, sync_channel};
use std::time::Duration;

/// Longest line read from a meter.
pub const MAX_LINE: usize = 64 << 10;

/// Which numbers an answer may hold.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Bound {
    /// Finite and `>= 0` (totals).
    NonNegative,
    /// Finite and `> 0` (capacities).
    Positive,
}

impl Bound {
    fn holds(self, v: f64) -> bool {
        v.is_finite()
            && match self {
                Self::NonNegative => v >= 0.0,
                Self::Positive => v > 0.0,
            }
    }

    /// What each number must be, and what they all are.
    fn words(self) -> (&'static str, &'static str) {
        match self {
            Self::NonNegative => ("finite number >= 0", "non-negative numbers"),
            Self::Positive => ("finite number > 0", "positive numbers"),
        }
    }
}

/// A running command meter: `what` names it in messages (`meter`, `capacity meter`).
pub(crate) struct Lines {
    what: &'static str,
    command: String,
    resources: Vec<String>,
    bound: Bound,
    child: Child,
    stdin: Option<ChildStdin>,
    lines: Receiver<std::io::Result<String>>,
    timeout: Duration,
    /// The numbers of an answer, kept until all are checked.
    parsed: Vec<f64>,
}

impl Lines {
    /// Starts `command` for the resources named `resources`; each answer may take up to
    /// `timeout` and must hold numbers within `bound`.
    pub(crate) fn spawn(
        what: &'static str,
        command: &str,
        resources: Vec<String>,
        bound: Bound,
        timeout: Duration,
    ) -> Result<Self, MeterError> {
        let mut child = std::process::Command::new("sh")
            .arg("-c")
            .arg(command)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .map_err(|e| MeterError(format!("cannot start the {what} {command:?} (sh -c): {e}")))?;
        let stdout = child.stdout.take().expect("piped");
        let stdin = child.stdin.take();
        // One line at a time, read on a thread of its own so that an answer can time out.
        let (tx, lines) = sync_channel(1);
        std::thread::spawn(move || {
            let mut r = BufReader::new(stdout);
            loop {
                let mut line = String::new();
                let got = (&mut r).take(MAX_LINE as u64 + 1).read_line(&mut line);
                let end = matches!(got, Ok(0) | Err(_));
                if tx.send(got.map(|_| line)).is_err() || end {
                    return;
                }
            }
        });
        Ok(Self {
            what,
            command: command.to_string(),
            resources,
            bound,
            child,
            stdin,
            lines,
            timeout,
            parsed: Vec::new(),
        })
    }

    /// The command as given.
    pub(crate) fn command(&self) -> &str {
        &self.command
    }

    fn fail(&self, step: u64, why: impl std::fmt::Display) -> MeterError {
        MeterError(format!(
            "the {} {:?}, asked for step {step}: {why}",
            self.what, self.command
        ))
    }

    /// How the meter ended, for the message when it stopped answering.
    fn ended(&mut self) -> String {
        match self.child.try_wait() {
            Ok(Some(status)) => format!("it ended ({status}) without answering"),
            _ => "it closed its standard output without answering".into(),
        }
    }

    /// Asks for step `step` and reads the answer's `values.len()` numbers into `values`
    /// (left as they were on an error).
    pub(crate) fn ask(&mut self, step: u64, values: &mut [f64]) -> Result<(), MeterError> {
        let asked = match self.stdin.as_mut() {
            Some(w) => writeln!(w, "{step}").and_then(|()| w.flush()),
            None => Err(std::io::ErrorKind::BrokenPipe.into()),
        };
        if asked.is_err() {
            let why = self.ended();
            return Err(self.fail(step, why));
        }
        let line = match self.lines.recv_timeout(self.timeout) {
            Ok(Ok(line)) if line.is_empty() => {
                let why = self.ended();
                return Err(self.fail(step, why));
            }
            Ok(Ok(line)) => line,
            Ok(Err(e)) => return Err(self.fail(step, format!("cannot read its answer: {e}"))),
            Err(RecvTimeoutError::Timeout) => {
                return Err(self.fail(step, format!("no answer within {} s", self.timeout.as_secs_f64())));
            }
            Err(RecvTimeoutError::Disconnected) => {
                let why = self.ended();
                return Err(self.fail(step, why));
            }
        };
        if line.len() > MAX_LINE {
            return Err(self.fail(step, format!("its answer is longer than {MAX_LINE} bytes")));
        }
        if !line.ends_with('\n') {
            let why = self.ended();
            return Err(self.fail(step, format!("{line:?} without an end of line: {why}")));
        }
        self.parse(step, line.trim_end(), values)
    }

    /// Parses an answer into `values`, all or nothing.
    fn parse(&mut self, step: u64, line: &str, values: &mut [f64]) -> Result<(), MeterError> {
        let fields: Vec<&str> = line.split([' ', '\t', ',']).filter(|f| !f.is_empty()).collect();
        let m = values.len();
        let (each, all) = self.bound.words();
        let want = || format!("expected {m} {all} ({})", self.resources.join(", "));
        if fields.len() != m {
            return Err(self.fail(
                step,
                format!("it answered {line:?}: {} fields, {}", fields.len(), want()),
            ));
        }
        let mut parsed = std::mem::take(&mut self.parsed);
        parsed.clear();
        for (j, f) in fields.iter().enumerate() {
            match f.parse::<f64>() {
                Ok(v) if self.bound.holds(v) => parsed.push(v),
                _ => {
                    return Err(self.fail(
                        step,
                        format!(
                            "it answered {line:?}: {f:?} for {} is not a {each}; {}",
                            self.resources[j],
                            want()
                        ),
                    ));
                }
            }
        }
        values.copy_from_slice(&parsed);
        self.parsed = parsed;
        Ok(())
    }
}

impl Drop for Lines {
    fn drop(&mut self) {
        // Closing its input tells a well-behaved meter to stop (a second to finish what it
        // writes); then it is stopped anyway.
        drop(self.stdin.take());
        for _ in 0..100 {
            if matches!(self.child.try_wait(), Ok(Some(_))) {
                return;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
