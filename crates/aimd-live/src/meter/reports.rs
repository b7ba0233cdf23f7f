//! The totals as the agents report them, added as the engine adds them.

use super::{Meter, MeterError};
use aimd_core::total_demand;

/// The agents' reported demands, each resource's added by [`aimd_core::total_demand`] (the
/// engine's own sum, so that a lockstep live run observes the simulated run's totals bit
/// for bit).
#[derive(Debug, Clone, Copy, Default)]
pub struct Reports;

impl Meter for Reports {
    fn totals(&mut self, _step: u64, reported: &[f64], n: usize, totals: &mut [f64]) -> Result<(), MeterError> {
        totals.fill(0.0);
        for (t, column) in totals.iter_mut().zip(reported.chunks(n.max(1))) {
            *t = total_demand(column);
        }
        Ok(())
    }

    fn describe(&self) -> String {
        "reports".into()
    }
}
