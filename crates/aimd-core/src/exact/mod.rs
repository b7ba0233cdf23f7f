//! The reduction seam: how the partial sums of chunks and shards become one number.
//!
//! Every sum the engine reports over agents (the total demand the control unit observes,
//! and the sums, costs, spreads and distances of a recorded step) is combined from
//! partials of fixed chunks of agents. The partials are added *exactly*, in a fixed-point
//! [`ExactSum`] whose integer limbs cover the whole range of `f64`, and the result is
//! rounded once, to nearest (ties to even). Integer addition is associative, so the
//! result is the same however the chunks are grouped: on one thread or many, in one
//! process or split into [`Shard`]s of any sizes, and across processes with a plain
//! integer `MPI_SUM` of the limbs.
//!
//! A shard is a contiguous range of the global agents starting on a chunk boundary. Its
//! engine computes its own chunks and hands its integer partials to a [`Combine`], which
//! sums them over all shards of the run and hands every shard the same total.

mod shards;
mod sum;

pub(crate) use shards::combine_exact;
pub use shards::{CHUNK_AGENTS, Combine, Shard, ThreadGroup, shard_ranges};
pub(crate) use sum::exact_sum_of_one;
pub use sum::{ExactSum, LIMBS};
