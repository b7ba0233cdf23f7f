//! A meter of the capacities that is an external command, speaking the totals meter's line
//! protocol (`lines.rs`): the headroom of each resource, step by step.

use super::lines::{Bound, Lines};
use super::{CapacityMeter, MeterError};
use std::time::Duration;

/// An external command (run by `sh -c`) that senses the capacities. For each step `k` the
/// control unit writes the line `k` to its standard input and reads one line of `m`
/// positive numbers from its standard output (separated by spaces, tabs or commas), the
/// capacities `C_j(k)` of the resources in the scenario's order, which the observation of
/// `x(k)` compares with. Its standard error is the control unit's. A line that is not `m`
/// finite numbers `> 0`, a meter that ends, or one that does not answer within the timeout
/// stops the run with a message naming the step and the line.
pub struct CapacityCommand(Lines);

impl std::fmt::Debug for CapacityCommand {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CapacityCommand")
            .field("command", &self.0.command())
            .finish_non_exhaustive()
    }
}

impl CapacityCommand {
    /// Starts `command` for the resources named `resources`; each answer may take up to
    /// `timeout`.
    pub fn spawn(command: &str, resources: Vec<String>, timeout: Duration) -> Result<Self, MeterError> {
        Lines::spawn("capacity meter", command, resources, Bound::Positive, timeout).map(Self)
    }
}

impl CapacityMeter for CapacityCommand {
    fn capacities(&mut self, step: u64, capacities: &mut [f64]) -> Result<(), MeterError> {
        self.0.ask(step, capacities)
    }

    fn describe(&self) -> String {
        format!("command {:?}", self.0.command())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn meter(script: &str) -> CapacityCommand {
        let names = vec!["cpu".to_string(), "ram".to_string()];
        CapacityCommand::spawn(script, names, Duration::from_secs(5)).unwrap()
    }

    fn ask(m: &mut CapacityCommand, step: u64) -> Result<[f64; 2], String> {
        let mut c = [1.0, 1.0];
        m.capacities(step, &mut c).map(|()| c).map_err(|e| e.to_string())
    }

    #[test]
    fn a_capacity_meter_answers_each_step_with_its_capacities() {
        let mut m = meter("while read k; do echo \"$((k + 1))\t0.5\"; done");
        assert_eq!(ask(&mut m, 0), Ok([1.0, 0.5]));
        assert_eq!(ask(&mut m, 9), Ok([10.0, 0.5]));
        assert!(m.describe().starts_with("command \"while read k"));
    }

    #[test]
    fn a_capacity_of_zero_or_less_nan_or_infinity_names_the_step_and_the_resource() {
        for (answer, field) in [("0", "0"), ("-1", "-1"), ("NaN", "NaN"), ("inf", "inf"), ("-0", "-0")] {
            let mut m = meter(&format!("while read k; do echo \"3 {answer}\"; done"));
            let mut c = [7.0, 7.0];
            let e = m.capacities(12, &mut c).unwrap_err().to_string();
            assert!(
                e.contains("the capacity meter")
                    && e.contains("asked for step 12")
                    && e.contains(&format!("{field:?} for ram is not a finite number > 0")),
                "{e}"
            );
            assert_eq!(c, [7.0, 7.0], "nothing written on an error");
        }
    }

    #[test]
    fn a_capacity_meter_with_the_wrong_count_or_gone_is_an_error() {
        let mut m = meter("while read k; do echo 1 2 3; done");
        let e = ask(&mut m, 4).unwrap_err();
        assert!(
            e.contains("asked for step 4") && e.contains("3 fields, expected 2 positive numbers (cpu, ram)"),
            "{e}"
        );
        let mut m = meter("read k; echo 1 2; exit 0");
        assert_eq!(ask(&mut m, 0), Ok([1.0, 2.0]));
        let e = ask(&mut m, 1).unwrap_err();
        assert!(e.contains("asked for step 1") && e.contains("without answering"), "{e}");
    }
}
