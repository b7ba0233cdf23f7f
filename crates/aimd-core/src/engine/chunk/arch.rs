//! Which copy of the chunk kernels runs where: the CPU's instruction set, detected once per
//! process, and the places a kernel runs in ([`Place`]: its own AVX2 copy, its own baseline
//! copy, or in line in a caller that is a copy already).

use crate::engine::kernel::CHUNK;

/// The instruction set chunks run in, detected once per process (see [`ColumnJob::chunk`]):
/// AVX2 on a CPU with AVX-512 too, which only S-AIMD's draws use (draws.rs; the chunk
/// kernels built for AVX-512 ran 5-10% slower at 10^6 agents on one thread).
pub(super) static ARCH: std::sync::LazyLock<pulp::Arch> = std::sync::LazyLock::new(|| match pulp::Arch::new() {
    #[cfg(target_arch = "x86_64")]
    pulp::Arch::V4(simd) => pulp::Arch::V3(*simd),
    arch => arch,
});

/// Set by the tests to run every chunk in the baseline copy, which a CPU with AVX2 would
/// otherwise never execute, and check that both copies give the same bits.
#[cfg(test)]
pub(super) static BASELINE_ONLY: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

#[inline(always)]
pub(super) fn arch() -> pulp::Arch {
    #[cfg(test)]
    if BASELINE_ONLY.load(std::sync::atomic::Ordering::Relaxed) {
        return pulp::Arch::Scalar;
    }
    *ARCH
}

/// The specialised copies of the chunk kernels, for a CPU with AVX2 and FMA (x86-64-v3):
/// `None` elsewhere on x86-64, where the run-time typed copy runs every chunk. Other
/// architectures compile the specialised copies for their own baseline (NEON on aarch64).
#[inline(always)]
pub(super) fn wide() -> Option<Wide> {
    #[cfg(target_arch = "x86_64")]
    return match arch() {
        pulp::Arch::V3(simd) => Some(Wide(simd)),
        _ => None,
    };
    #[cfg(not(target_arch = "x86_64"))]
    Some(Wide)
}

/// The shortest chunk whose S-AIMD decrease computes its draws inside the loop, in the
/// AVX-512 copy ([`FusedDraws`]), on a CPU that has AVX-512 DQ/VL: full chunks only. Shorter
/// chunks fill the draws first (in AVX-512 too) and run the decrease in AVX2, where a small
/// column's blocks of 8/4/1 ([`kernel::update`]) are fast: in AVX-512 those blocks ran about
/// twice as slow (60 to 1,000 agents), while full chunks gained about 5% at 10^5 agents.
#[cfg(target_arch = "x86_64")]
pub(super) const FUSED_DRAWS_MIN: usize = CHUNK;

/// Where a chunk's kernels run: a function of their own per set of kernel types, in AVX2
/// ([`Wide`]) or in the baseline instruction set ([`Baseline`]), or in line, in a caller
/// that is such a copy already ([`InLine`]: the plain step, [`StepOp`]).
pub(super) trait Place: Copy {
    fn run<Op: pulp::WithSimd>(self, op: Op) -> Op::Output;
}

/// The specialised copy, compiled for AVX2 and FMA on x86-64 (a function of its own: its
/// target features keep it out of its caller).
#[derive(Clone, Copy)]
pub(super) struct Wide(#[cfg(target_arch = "x86_64")] pulp::x86::V3);

impl Place for Wide {
    #[inline(always)]
    fn run<Op: pulp::WithSimd>(self, op: Op) -> Op::Output {
        #[cfg(target_arch = "x86_64")]
        return pulp::Simd::vectorize(self.0, op);
        #[cfg(not(target_arch = "x86_64"))]
        op.with_simd(pulp::Scalar)
    }
}

/// The run-time typed copy, in the baseline instruction set, out of line.
#[derive(Clone, Copy)]
pub(super) struct Baseline;

impl Place for Baseline {
    #[inline(always)]
    fn run<Op: pulp::WithSimd>(self, op: Op) -> Op::Output {
        baseline(op)
    }
}

#[inline(never)]
pub(super) fn baseline<Op: pulp::WithSimd>(op: Op) -> Op::Output {
    op.with_simd(pulp::Scalar)
}

/// Kernels in line, in the caller's instruction-set copy (the operations ignore the `Simd`
/// token they are given: they are compiled for the copy they are inlined into).
#[derive(Clone, Copy)]
pub(super) struct InLine;

impl Place for InLine {
    #[inline(always)]
    fn run<Op: pulp::WithSimd>(self, op: Op) -> Op::Output {
        op.with_simd(pulp::Scalar)
    }
}
