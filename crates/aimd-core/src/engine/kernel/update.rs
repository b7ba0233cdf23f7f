//! One chunk's step ([`update`]): each present agent increases or backs off and updates its
//! average, and the chunk's partial sums come back; small populations run in blocks.

use super::clock::Clock;
use super::decrease::{Decrease, NoDecrease};
use super::heard::{Heard, Nobody};
use super::lanes::{add_in_order, first_non_finite, fold_lanes, lane_sum2};
use super::param::Param;
use super::{CHUNK, ChunkOut};

/// One chunk's step, for every algorithm, channel and averaging: each present agent that
/// heard an event backs off by `rule`, the others add `alpha`; the average moves by `clock`.
/// Returns the chunk's partial sums: the [`lane_sum`] of the new demands and, for the
/// finiteness check, a sum of the new averages (and of the raw factors where the rule's
/// need checking, see [`Decrease::bad_factor`]; a non-finite factor is the chunk's error
/// before any non-finite demand or average).
///
/// Where the type says every agent is present and hears the same (a fixed population on a
/// perfect channel, the common case) and the chunk is not a full one (a small population's
/// column, or a large one's last chunk), the chunk runs in blocks of 8 agents, then one of
/// 4, then single agents ([`blocks`]): each block reads its agents, computes and then writes
/// them, so it vectorises without the runtime check that the arrays do not overlap which a
/// loop over agents needs and without a scalar loop over the last agents, and the sums are
/// taken in the same pass in the order of [`lane_sum`] (callgrind, `steps 60 20000`, one
/// thread: 64.0M -> 54.5M instructions for D-AIMD, 87.8M -> 79.8M for S-AIMD). Otherwise
/// (per-agent bits or ages, or a full chunk, over which those fixed costs are spread and
/// where S-AIMD's blocks spill registers: `steps 100000 40 stochastic` took 2.6% more
/// instructions in blocks) a loop over agents does the update and the sums follow it: with
/// the sums in that loop, the loop did not vectorise (a reduction across blocks of 8), and a
/// chunk is still in L1 for them.
#[inline(always)]
pub(crate) fn update<H: Heard, A: Param, D: Decrease, C: Clock>(
    x: &mut [f64],
    xbar: &mut [f64],
    heard: H,
    alpha: A,
    rule: D,
    clock: C,
) -> ChunkOut {
    let n = x.len();
    let xbar = &mut xbar[..n];
    // Written out, not a closure: LLVM kept a closure returning S-AIMD's larger tuple out of
    // line (a call and its stack traffic on every decreasing column).
    let w = (heard.span(0, n), alpha.span(0, n), rule.span(0, n), clock.span(0, n));
    let (sum_x, clamped, finite) = if H::SAME_FOR_ALL && C::ALL_PRESENT && n < CHUNK {
        blocks(w, x, xbar)
    } else {
        let mut clamped = 0u64;
        for (i, (x, xbar)) in x.iter_mut().zip(xbar.iter_mut()).enumerate() {
            let (xn, an) = update_agent(w, i, *x, *xbar, &mut clamped);
            (*x, *xbar) = (xn, an);
        }
        let (sum_x, sum_avg) = lane_sum2(x, xbar);
        (sum_x, clamped, sum_avg.is_finite() && w.2.bad_factor().is_none())
    };
    let mut out = ChunkOut {
        sum_x,
        clamped,
        bad: None,
        lost: 0,
    };
    // The sum of the averages is only a finiteness check: one add per element.
    if !(sum_x.is_finite() && finite) {
        out.bad = (w.2.bad_factor())
            .or_else(|| first_non_finite(x, "demand"))
            .or_else(|| first_non_finite(xbar, "average"));
    }
    out
}

/// One agent's new demand and average from its demand `x` and average `xbar`; its inputs are
/// spanned to the chunk, so `i` is below every length. An absent agent holds still.
#[inline(always)]
pub(super) fn update_agent<H: Heard, A: Param, D: Decrease, C: Clock>(
    (heard, alpha, rule, clock): (H, A, D, C),
    i: usize,
    x: f64,
    xbar: f64,
    clamped: &mut u64,
) -> (f64, f64) {
    if clock.active(i) {
        let xn = if heard.at(i) {
            rule.decrease(i, x, clamped)
        } else {
            x + alpha.at(i)
        };
        (xn, clock.update(i, xbar, xn))
    } else {
        (x, xbar)
    }
}

/// The block path of [`update`] (every agent present and hearing the same): blocks of 8
/// agents whose new demands go into 8 lanes, then at most one block of 4 and single agents,
/// whose new demands are added after the lanes in order: the sum of [`lane_sum`] over the
/// new demands, bit for bit. The new averages and the raw factors are added up only to see
/// whether all are finite, so in any order (into 4 lanes, which leaves registers for the
/// update; see [`Decrease::bad_factor`]), and so are the clamped counts. Returns the sum of
/// the demands, the clamped count and whether the averages and factors are all finite or
/// their sum overflowed (then the caller looks for the first non-finite one).
#[inline(always)]
pub(super) fn blocks<H: Heard, A: Param, D: Decrease, C: Clock>(
    w: (H, A, D, C),
    x: &mut [f64],
    xbar: &mut [f64],
) -> (f64, u64, bool) {
    let n = x.len();
    let xbar = &mut xbar[..n];
    let mut lx = [0.0f64; 8];
    let mut acc = Checks::default();
    let mut base = 0;
    while base + 8 <= n {
        let nx = block::<8, H, A, D, C>(w, base, x, xbar, &mut acc);
        for k in 0..8 {
            lx[k] += nx[k];
        }
        base += 8;
    }
    let mut sx = fold_lanes(lx, &[]);
    if base + 4 <= n {
        let nx = block::<4, H, A, D, C>(w, base, x, xbar, &mut acc);
        sx = add_in_order(sx, &nx);
        base += 4;
    }
    while base < n {
        let [nx] = block::<1, H, A, D, C>(w, base, x, xbar, &mut acc);
        sx += nx;
        base += 1;
    }
    let f = acc.finite;
    let finite = ((f[0] + f[1]) + (f[2] + f[3])).is_finite();
    (sx, acc.clamped.iter().sum(), finite)
}

/// The lanes of [`blocks`]' checks: the sum of the new averages and raw factors (only its
/// finiteness counts) and the clamped counts, each agent `k` of a block in lane `k % 4`.
#[derive(Default)]
pub(super) struct Checks {
    finite: [f64; 4],
    clamped: [u64; 4],
}

/// Agents `base..base + W` (`W` 8, 4 or 1): all read, then all computed, then all written,
/// so no store can change a later read and the block vectorises as it stands. Returns the
/// new demands; the averages and factors go into `acc`.
#[inline(always)]
pub(super) fn block<const W: usize, H: Heard, A: Param, D: Decrease, C: Clock>(
    (heard, alpha, rule, clock): (H, A, D, C),
    base: usize,
    x: &mut [f64],
    xbar: &mut [f64],
    acc: &mut Checks,
) -> [f64; W] {
    let w = (
        heard.span(base, W),
        alpha.span(base, W),
        rule.span(base, W),
        clock.span(base, W),
    );
    let x: &mut [f64; W] = (&mut x[base..base + W]).try_into().expect("a block of W agents");
    let xbar: &mut [f64; W] = (&mut xbar[base..base + W]).try_into().expect("a block of W agents");
    let (x0, a0) = (*x, *xbar);
    let (mut nx, mut na) = ([0.0f64; W], [0.0f64; W]);
    for k in 0..W {
        (nx[k], na[k]) = update_agent(w, k, x0[k], a0[k], &mut acc.clamped[k % 4]);
        acc.finite[k % 4] += na[k];
        if D::RAW {
            acc.finite[k % 4] += w.2.raw(k);
        }
    }
    (*x, *xbar) = (nx, na);
    nx
}

/// Additive increase, shared by every algorithm: `x += alpha`.
#[inline(always)]
pub(crate) fn increase<A: Param, C: Clock>(x: &mut [f64], xbar: &mut [f64], alpha: A, clock: C) -> ChunkOut {
    update(x, xbar, Nobody, alpha, NoDecrease, clock)
}
