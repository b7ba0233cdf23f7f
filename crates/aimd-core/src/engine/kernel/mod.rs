//! The per-chunk update loops: pure functions over slices, no allocation, no dispatch.
//!
//! One chunk is a fixed range of agents for one resource. The engine hands each chunk its
//! demands `x`, averages `xbar` and, for a decrease, the raw scaling factors; the kernel
//! updates both arrays in place and returns the chunk's partial sums. Partial sums are
//! combined in chunk order, so results do not depend on how chunks are scheduled.

/// Agents per chunk ([`CHUNK_AGENTS`](crate::CHUNK_AGENTS)).
pub(crate) const CHUNK: usize = crate::exact::CHUNK_AGENTS;

mod clock;
mod decrease;
mod heard;
mod lanes;
mod param;
mod strips;
#[cfg(test)]
mod tests;
mod update;

pub(crate) use clock::{AgentClocks, Ages, AnyClock, Clock, Ewma, Forgetting, Held, SharedClock};
pub(crate) use decrease::{Classic, Decrease, Deterministic, Stochastic, scaling_factors};
pub(crate) use heard::{AnyHeard, Everyone, Heard};
pub(crate) use lanes::{first_non_finite, lane_sum};
pub(crate) use param::{Column, Param};
pub(crate) use strips::{Factors, Ratios, update_in_strips};
pub(crate) use update::{increase, update};

/// What one chunk reports back.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct ChunkOut {
    /// Sum of the new demands.
    pub sum_x: f64,
    /// Clamped `lambda` evaluations.
    pub clamped: u64,
    /// First non-finite value in the chunk: (offset, quantity, value).
    pub bad: Option<(usize, &'static str, f64)>,
    /// Event bits the chunk's agents missed (lossy channel).
    pub lost: u64,
}
