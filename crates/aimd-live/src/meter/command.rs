//! A meter of the totals that is an external command: started once, asked for each step's
//! totals on its standard input, answering one line of numbers on its standard output
//! (the line protocol of `lines.rs`, which the capacity meter speaks too).

use super::lines::{Bound, Lines};
use super::{Meter, MeterError};
use std::time::Duration;

/// An external command (run by `sh -c`) that senses the totals. For each step `k` the
/// control unit writes the line `k` to its standard input and reads one line of `m`
/// non-negative numbers from its standard output (separated by spaces, tabs or commas), the
/// totals of the resources in the scenario's order. Its standard error is the control
/// unit's. A line that is not `m` such numbers, a meter that ends, or one that does not
/// answer within the timeout stops the run with a message naming the step and the line.
pub struct Command(Lines);

impl std::fmt::Debug for Command {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Command")
            .field("command", &self.0.command())
            .finish_non_exhaustive()
    }
}

impl Command {
    /// Starts `command` for the resources named `resources`; each answer may take up to
    /// `timeout`.
    pub fn spawn(command: &str, resources: Vec<String>, timeout: Duration) -> Result<Self, MeterError> {
        Lines::spawn("meter", command, resources, Bound::NonNegative, timeout).map(Self)
    }
}

impl Meter for Command {
    fn totals(&mut self, step: u64, _reported: &[f64], _n: usize, totals: &mut [f64]) -> Result<(), MeterError> {
        self.0.ask(step, totals)
    }

    fn describe(&self) -> String {
        format!("command {:?}", self.0.command())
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
