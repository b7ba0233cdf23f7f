//! How the control unit senses the total demand `S_j(k)` of each resource: from the
//! agents' reports (the default), or from a meter of its own, an external command that
//! prints the `m` totals each step (a power meter, `/proc`, a rate counter), so that the
//! totals come from what the resources actually carry rather than from what agents say.
//!
//! One trait, one file per way: [`Reports`] and [`Command`].

mod command;
mod reports;

pub use command::{Command, MeterError};
pub use reports::Reports;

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
