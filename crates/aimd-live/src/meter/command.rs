//! A meter that is an external command: started once, asked for each step's totals on its
//! standard input, answering one line of numbers on its standard output.

use super::Meter;
use std::io::{BufRead, BufReader, Read, Write};
use std::process::{Child, ChildStdin, Stdio};
use std::sync::mpsc::{Receiver, RecvTimeoutError, sync_channel};
use std::time::Duration;

/// Longest line read from a meter.
pub const MAX_LINE: usize = 64 << 10;

/// A meter that could not give a step's totals: the message names the meter, the step and
/// what was wrong.
#[derive(Debug, Clone, thiserror::Error)]
#[error("{0}")]
pub struct MeterError(pub String);

/// An external command (run by `sh -c`) that senses the totals. For each step `k` the
/// control unit writes the line `k` to its standard input and reads one line of `m`
/// non-negative numbers from its standard output (separated by spaces, tabs or commas), the
/// totals of the resources in the scenario's order. Its standard error is the control
/// unit's. A line that is not `m` such numbers, a meter that ends, or one that does not
/// answer within the timeout stops the run with a message naming the step and the line.
pub struct Command {
    command: String,
    resources: Vec<String>,
    child: Child,
    stdin: Option<ChildStdin>,
    lines: Receiver<std::io::Result<String>>,
    timeout: Duration,
}

impl std::fmt::Debug for Command {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Command")
            .field("command", &self.command)
            .finish_non_exhaustive()
    }
}

impl Command {
    /// Starts `command` for the resources named `resources`; each answer may take up to
    /// `timeout`.
    pub fn spawn(command: &str, resources: Vec<String>, timeout: Duration) -> Result<Self, MeterError> {
        let mut child = std::process::Command::new("sh")
            .arg("-c")
            .arg(command)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .map_err(|e| MeterError(format!("cannot start the meter {command:?} (sh -c): {e}")))?;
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
            command: command.to_string(),
            resources,
            child,
            stdin,
            lines,
            timeout,
        })
    }

    fn fail(&self, step: u64, what: impl std::fmt::Display) -> MeterError {
        MeterError(format!("the meter {:?}, asked for step {step}: {what}", self.command))
    }

    /// How the meter ended, for the message when it stopped answering.
    fn ended(&mut self) -> String {
        match self.child.try_wait() {
            Ok(Some(status)) => format!("it ended ({status}) without answering"),
            _ => "it closed its standard output without answering".into(),
        }
    }

    /// Parses an answer into `totals`.
    fn parse(&self, step: u64, line: &str, totals: &mut [f64]) -> Result<(), MeterError> {
        let fields: Vec<&str> = line.split([' ', '\t', ',']).filter(|f| !f.is_empty()).collect();
        let m = totals.len();
        let want = || format!("expected {m} non-negative numbers ({})", self.resources.join(", "));
        if fields.len() != totals.len() {
            return Err(self.fail(
                step,
                format!("it answered {line:?}: {} fields, {}", fields.len(), want()),
            ));
        }
        for (j, (t, f)) in totals.iter_mut().zip(&fields).enumerate() {
            match f.parse::<f64>() {
                Ok(v) if v.is_finite() && v >= 0.0 => *t = v,
                _ => {
                    return Err(self.fail(
                        step,
                        format!(
                            "it answered {line:?}: {f:?} for {} is not a finite number >= 0; {}",
                            self.resources[j],
                            want()
                        ),
                    ));
                }
            }
        }
        Ok(())
    }
}

impl Meter for Command {
    fn totals(&mut self, step: u64, _reported: &[f64], _n: usize, totals: &mut [f64]) -> Result<(), MeterError> {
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
        self.parse(step, line.trim_end(), totals)
    }

    fn describe(&self) -> String {
        format!("command {:?}", self.command)
    }
}

impl Drop for Command {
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

#[cfg(test)]
mod tests {
    use super::*;

    fn meter(script: &str, timeout_ms: u64) -> Command {
        let names = vec!["cpu".to_string(), "ram".to_string()];
        Command::spawn(script, names, Duration::from_millis(timeout_ms)).unwrap()
    }

    fn ask(m: &mut Command, step: u64) -> Result<[f64; 2], String> {
        let mut t = [0.0; 2];
        m.totals(step, &[], 0, &mut t).map(|()| t).map_err(|e| e.to_string())
    }

    #[test]
    fn a_meter_answers_each_step_with_its_totals() {
        let mut m = meter("while read k; do echo \"$k, 2.5\"; done", 5_000);
        assert_eq!(ask(&mut m, 0), Ok([0.0, 2.5]));
        assert_eq!(ask(&mut m, 7), Ok([7.0, 2.5]));
        assert_eq!(m.describe(), "command \"while read k; do echo \\\"$k, 2.5\\\"; done\"");
    }

    #[test]
    fn a_bad_answer_names_the_meter_the_step_and_the_field() {
        let mut m = meter("while read k; do echo \"1 -2\"; done", 5_000);
        let e = ask(&mut m, 3).unwrap_err();
        assert!(e.contains("asked for step 3") && e.contains("\"-2\" for ram"), "{e}");
        let mut m = meter("while read k; do echo \"1 2 3\"; done", 5_000);
        let e = ask(&mut m, 0).unwrap_err();
        assert!(
            e.contains("3 fields, expected 2 non-negative numbers (cpu, ram)"),
            "{e}"
        );
        let mut m = meter("read k; echo 1 NaN", 5_000);
        assert!(
            ask(&mut m, 0)
                .unwrap_err()
                .contains("\"NaN\" for ram is not a finite number")
        );
    }

    #[test]
    fn a_meter_that_ends_or_hangs_is_an_error() {
        let mut m = meter("read k; echo 1 2; exit 3", 5_000);
        assert_eq!(ask(&mut m, 0), Ok([1.0, 2.0]));
        let e = ask(&mut m, 1).unwrap_err();
        assert!(e.contains("asked for step 1") && e.contains("without answering"), "{e}");
        let mut m = meter("read k; sleep 10", 200);
        let e = ask(&mut m, 0).unwrap_err();
        assert!(e.contains("no answer within 0.2 s"), "{e}");
        let mut m = meter("read k; printf '1 2'", 5_000);
        assert!(ask(&mut m, 0).unwrap_err().contains("without an end of line"));
    }
}
