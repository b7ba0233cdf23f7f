//! [`update_in_strips`]: a chunk's step with the cost's ratios computed strip by strip, each
//! strip's data still in L1 from the pass that computes them to the update and its sums.

use super::clock::Clock;
use super::decrease::{Decrease, Deterministic, Stochastic};
use super::heard::Heard;
use super::lanes::{first_non_finite, fold_lanes};
use super::param::Param;
use super::update::{update, update_agent};
use super::{CHUNK, ChunkOut};

/// Agents per strip of [`update_in_strips`]: a multiple of 8 (the lanes of [`lane_sum`]) that
/// divides [`CHUNK`], small enough that a strip's demands, averages, factors and cost codes
/// (28 bytes per agent: 14 KB) stay in L1 from the pass that computes the factors to the
/// update and its sums, and large enough that the three loops' fixed costs are spread thin.
pub(crate) const STRIP: usize = 512;

/// Raw scaling factors computed strip by strip ([`update_in_strips`]): agents
/// `lo..lo + out.len()` of the chunk at their averages `xbar` into `out`.
pub(crate) trait Factors: Copy {
    fn fill(self, lo: usize, xbar: &[f64], out: &mut [f64]);
}

/// A decrease rule that can take its raw factors a strip at a time ([`update_in_strips`]).
pub(crate) trait Ratios: Copy {
    type With<'l>: Decrease;
    /// The rule of agents `lo..lo + len` with their factors `lambda`; the rule's own
    /// `lambda` is not read (the strips bring theirs).
    fn strip<'l>(self, lo: usize, len: usize, lambda: &'l [f64]) -> Self::With<'l>;
}

impl<B: Param> Ratios for Deterministic<'_, B> {
    type With<'l> = Deterministic<'l, B>;
    #[inline(always)]
    fn strip<'l>(self, lo: usize, len: usize, lambda: &'l [f64]) -> Deterministic<'l, B> {
        Deterministic {
            lambda,
            gamma: self.gamma,
            beta: self.beta.span(lo, len),
            check: self.check,
        }
    }
}

impl<B: Param, U: Param> Ratios for Stochastic<'_, B, U> {
    type With<'l> = Stochastic<'l, B, U>;
    #[inline(always)]
    fn strip<'l>(self, lo: usize, len: usize, lambda: &'l [f64]) -> Stochastic<'l, B, U> {
        Stochastic {
            lambda,
            gamma: self.gamma,
            uniform: self.uniform.span(lo, len),
            beta: self.beta.span(lo, len),
            check: self.check,
        }
    }
}

/// [`update`] with the raw factors computed by `factors` into `buf` (the chunk's length)
/// and checked for finiteness, the fresh values of a cost. Where `update` would loop over
/// agents (a full chunk, or per-agent bits or ages), the chunk goes in strips of [`STRIP`]
/// agents: the factors of a strip, its update, then its sums, the strip's data still in L1
/// (a whole chunk's demands, averages, factors and codes are 57 KB, more than L1, so `update`
/// read the averages and factors back from L2). The demands' sum has the bits of
/// [`lane_sum`] over the chunk (its 8 lanes carried from strip to strip, the agents past the
/// last block of 8 added after them), the clamped count is the same, and the first
/// non-finite factor is the chunk's error before any demand or average, as in `update`.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(crate) fn update_in_strips<H: Heard, A: Param, R: Ratios, C: Clock, F: Factors>(
    x: &mut [f64],
    xbar: &mut [f64],
    heard: H,
    alpha: A,
    rule: R,
    clock: C,
    factors: F,
    buf: &mut [f64],
) -> ChunkOut {
    let n = x.len();
    let xbar = &mut xbar[..n];
    if H::SAME_FOR_ALL && C::ALL_PRESENT && n < CHUNK {
        // The blocks take their sums in the update's pass already.
        let lambda = &mut buf[..n];
        factors.fill(0, xbar, lambda);
        return update(x, xbar, heard, alpha, rule.strip(0, n, lambda), clock);
    }
    let buf = &mut buf[..STRIP.min(n)];
    let (mut lx, mut la) = ([0.0f64; 8], [0.0f64; 8]);
    let mut clamped = 0u64;
    let mut bad = None;
    let mut lo = 0;
    while lo < n {
        let len = STRIP.min(n - lo);
        let (xs, xbs, lambda) = (&mut x[lo..lo + len], &mut xbar[lo..lo + len], &mut buf[..len]);
        factors.fill(lo, xbs, lambda);
        let w = (
            heard.span(lo, len),
            alpha.span(lo, len),
            rule.strip(lo, len, lambda).span(0, len),
            clock.span(lo, len),
        );
        for (i, (x, xbar)) in xs.iter_mut().zip(xbs.iter_mut()).enumerate() {
            let (xn, an) = update_agent(w, i, *x, *xbar, &mut clamped);
            (*x, *xbar) = (xn, an);
        }
        let factor_sum = strip_lanes(xs, xbs, lambda, &mut lx, &mut la);
        if bad.is_none() && !factor_sum.is_finite() {
            bad = first_non_finite(lambda, "gradient").map(|(i, what, v)| (lo + i, what, v));
        }
        lo += len;
    }
    let tail = n - n % 8;
    let sum_x = fold_lanes(lx, &x[tail..]);
    let mut out = ChunkOut {
        sum_x,
        clamped,
        bad,
        lost: 0,
    };
    // The sum of the averages is only a finiteness check.
    if bad.is_none() && !(sum_x.is_finite() && fold_lanes(la, &xbar[tail..]).is_finite()) {
        out.bad = first_non_finite(x, "demand").or_else(|| first_non_finite(xbar, "average"));
    }
    out
}

/// Adds a strip's demands and averages to the lanes `lx`, `la` carried over the chunk (its
/// blocks of 8; the agents past them, in the chunk's last strip only, are left to the
/// caller) and returns the sum of its factors (only its finiteness counts), in one pass.
#[inline(always)]
pub(super) fn strip_lanes(x: &[f64], xbar: &[f64], lambda: &[f64], lx: &mut [f64; 8], la: &mut [f64; 8]) -> f64 {
    let n = x.len();
    let (mut rx, mut ra, mut rl) = (x, &xbar[..n], &lambda[..n]);
    let (mut sx, mut sa, mut sl) = (*lx, *la, [0.0f64; 8]);
    while rx.len() >= 8 && ra.len() >= 8 && rl.len() >= 8 {
        let ((bx, tx), (ba, ta), (bl, tl)) = (rx.split_at(8), ra.split_at(8), rl.split_at(8));
        for k in 0..8 {
            sx[k] += bx[k];
            sa[k] += ba[k];
            sl[k] += bl[k];
        }
        (rx, ra, rl) = (tx, ta, tl);
    }
    (*lx, *la) = (sx, sa);
    fold_lanes(sl, rl)
}
