//! How the control unit senses each step: the total demand `S_j(k)` of each resource (what
//! the resources carry), from the agents' reports (the default) or from a meter of its own,
//! an external command that prints the `m` totals each step (a power meter, `/proc`, a rate
//! counter), so that the totals come from what the resources actually carry rather than
//! from what agents say; and, optionally, the capacities `C_j(k)` (the headroom), from a
//! command that prints the `m` capacities each step, in place of the scenario's schedule.
//!
//! One trait per quantity, one file per way: [`Meter`] by [`Reports`] and [`Command`],
//! [`CapacityMeter`] by [`CapacityCommand`]; both commands speak the line protocol of
//! `lines.rs`.

mod capacity;
mod command;
mod lines;
mod reports;

pub use capacity::CapacityCommand;
pub use command::Command;
pub use lines::MAX_LINE;
pub use reports::Reports;

/// A meter that could not give a step's totals or capacities: the message names the meter,
/// the step and what was wrong.
#[derive(Debug, Clone, thiserror::Error)]
#[error("{0}")]
pub struct MeterError(pub String);

/// A source of the totals the control unit observes.
///
/// ```
/// use aimd_live::meter::{Meter, Reports};
///
/// // Two agents, two resources, column-major: resource 0's demands, then resource 1's.
/// let reported = [1.0, 2.0, 0.5, 0.25];
/// let mut totals = [0.0; 2];
/// Reports.totals(7, &reported, 2, &mut totals)?;
/// assert_eq!(totals, [3.0, 0.75]);
/// # Ok::<(), aimd_live::meter::MeterError>(())
/// ```
pub trait Meter: Send {
    /// The totals of step `step` into `totals` (one per resource). `reported` holds the
    /// demands the agents reported for it, column-major `n x m` (0 for absent agents).
    fn totals(&mut self, step: u64, reported: &[f64], n: usize, totals: &mut [f64]) -> Result<(), MeterError>;
    /// What it is, for messages and summaries (`reports`, `command "..."`).
    fn describe(&self) -> String;
}

/// A source of the capacities the control unit compares the totals of each step with: the
/// headroom the resources have now, measured, instead of the scenario's `C_j(k)`.
///
/// ```
/// # #[cfg(unix)] {
/// use aimd_live::meter::{CapacityCommand, CapacityMeter};
/// use std::time::Duration;
///
/// // 10 on the first resource until step 5, then 6; 4 on the second throughout.
/// let script = r#"while read k; do if [ "$k" -lt 5 ]; then echo 10 4; else echo 6 4; fi; done"#;
/// let names = vec!["cpu".to_string(), "ram".to_string()];
/// let mut meter = CapacityCommand::spawn(script, names, Duration::from_secs(5))?;
/// let mut c = [0.0; 2];
/// meter.capacities(4, &mut c)?;
/// assert_eq!(c, [10.0, 4.0]);
/// meter.capacities(5, &mut c)?;
/// assert_eq!(c, [6.0, 4.0]);
/// # }
/// # Ok::<(), aimd_live::meter::MeterError>(())
/// ```
pub trait CapacityMeter: Send {
    /// The capacities of step `step` into `capacities` (one per resource, each finite and
    /// `> 0`); on an error `capacities` is left as it was.
    fn capacities(&mut self, step: u64, capacities: &mut [f64]) -> Result<(), MeterError>;
    /// What it is, for messages and summaries (`command "..."`).
    fn describe(&self) -> String;
}
