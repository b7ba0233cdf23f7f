//! A whole run and what it records: the simulation loop over the engine's steps
//! ([`simulate`](crate::simulate)), its records and metrics, the timeseries both front ends
//! write, how the averages follow moving capacities, parameter sweeps, and the predicted
//! event counts.

pub(crate) mod events;
pub(crate) mod metrics;
pub(crate) mod recovery;
pub(crate) mod results;
pub(crate) mod simulate;
pub(crate) mod sweep;
pub(crate) mod sweep_result;
pub(crate) mod timeseries;
pub(crate) mod tracking;
