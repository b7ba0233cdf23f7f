//! The shard-local update of one resource column: the one dispatch from a run's settings
//! (algorithm, per-agent or common parameters, perfect or faulty channel, population,
//! averaging) to the generic [`kernel::update`], chunk by chunk.
//!
//! Everything that varies per run is resolved here once per chunk into the kernel's type
//! parameters ([`Heard`], [`Param`], [`Decrease`](kernel::Decrease), [`Clock`]), so the
//! loops over agents are monomorphic: no per-agent dispatch, and no allocation (the
//! per-thread scratch is allocated on a thread's first chunk and reused).
//!
//! Two kinds of kernel copies, chosen per chunk ([`ColumnJob::chunk`]):
//! - *specialised*, on a CPU with AVX2 and FMA ([`Wide`]): one copy per set of kernel types
//!   of a perfect channel (who heard is everyone, `alpha` and `beta` common or per agent,
//!   each averaging clock), compiled for AVX2; the plain step of a small population
//!   ([`StepOp`]) has its kernels in line;
//! - *run-time typed* ([`Baseline`]): one copy per algorithm, compiled for the baseline
//!   instruction set, whose types decide at run time per element what the specialised types
//!   decide at compile time ([`kernel::AnyClock`], [`kernel::AnyHeard`], [`Column`]). It runs
//!   a faulty channel's chunks everywhere (their per-agent bits, decided before the kernel,
//!   cost more than the kernel: an AVX2 or specialised copy bought nothing there) and every
//!   chunk on a CPU without AVX2.
//!
//! Each copy is a function of its own. Inlined into one dispatch, every path sat in one
//! function per instruction set, which took LLVM about 15 minutes on one core; a
//! specialised baseline copy of every path cost a fifth of the crate's build for CPUs that
//! are rare (docs/architecture.md, "Build time"). The numbers are the same bits in every
//! copy: each element gets the same operations (Rust contracts nothing into FMA), and the
//! sums run over fixed lanes.

mod arch;
mod job;
#[cfg(test)]
mod tests;

pub(crate) use job::{ColumnJob, RunJob};
