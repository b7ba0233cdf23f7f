//! The control unit and its policies, and the signal path from it to the agents.
//!
//! This is the seam of the system: the [`ControlUnit`] sees only the total demand per
//! resource and emits one bit per resource per step; the [`SignalPath`] carries those bits
//! to the agents (with the run's delay `d`), who see nothing else. The channel's faults
//! (lost bits, late agents, [`crate::Channel`]) act on what the path delivers.
//!
//! - `unit.rs`: the control unit of Algorithm 1 (bits, counts, current thresholds);
//! - `policy.rs`: the integral rule, as the control unit runs it. The policies themselves
//!   ([`ControlPolicy`]: fixed, or integral, with their parameters and validation) are a
//!   setting of the run, in model/control.rs. A new policy is a variant of [`ControlPolicy`]
//!   there and its rule here beside the integral one, run by [`ControlUnit::observe`];
//! - `signal.rs`: the delay line.

mod policy;
mod signal;
mod unit;

pub use signal::SignalPath;
pub use unit::ControlUnit;
