//! The control unit and its policies, and the signal path from it to the agents.
//!
//! This is the seam of the system: the [`ControlUnit`] sees only the total demand per
//! resource and emits one bit per resource per step; the [`SignalPath`] carries those bits
//! to the agents (with the run's delay `d`), who see nothing else. The channel's faults
//! (lost bits, late agents, [`crate::Channel`]) act on what the path delivers.
//!
//! - `unit.rs`: the control unit of Algorithm 1 (bits, counts, current thresholds);
//! - `policy.rs`: how it sets its event levels ([`ControlPolicy`]: fixed, or the integral
//!   rule, whose configuration, validation and update live together there). A new policy is
//!   a variant of [`ControlPolicy`] with its rule beside the integral one, run by
//!   [`ControlUnit::observe`];
//! - `signal.rs`: the delay line.

mod policy;
mod signal;
mod unit;

#[cfg(test)]
pub(crate) use policy::VARIANTS;
pub use policy::{ControlPolicy, MAX_ADAPTIVE_THRESHOLD};
pub use signal::SignalPath;
pub use unit::ControlUnit;
