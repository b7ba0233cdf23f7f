//! Sums over a chunk in 8 fixed lanes (vectorisable and reproducible), and the first
//! non-finite value of a slice.

/// Sum with 8 independent lanes: vectorisable, and fixed-order so it is reproducible.
#[inline(always)]
pub(crate) fn lane_sum(v: &[f64]) -> f64 {
    let mut lanes = [0.0f64; 8];
    let mut rest = v;
    // `split_at` rather than an iterator adaptor: in the large kernel functions LLVM stops
    // inlining `chunks_exact`/`zip`, and the outlined iterator does not vectorise.
    while rest.len() >= 8 {
        let (block, tail) = rest.split_at(8);
        for k in 0..8 {
            lanes[k] += block[k];
        }
        rest = tail;
    }
    fold_lanes(lanes, rest)
}

/// [`lane_sum`] of `a` and of `b` (`b` at least as long) in one pass: the same lanes added
/// in the same order, so the same two sums, with one loop's overhead instead of two (what
/// counts for small chunks).
#[inline(always)]
pub(crate) fn lane_sum2(a: &[f64], b: &[f64]) -> (f64, f64) {
    let (mut ra, mut rb) = (a, &b[..a.len()]);
    let (mut la, mut lb) = ([0.0f64; 8], [0.0f64; 8]);
    while ra.len() >= 8 && rb.len() >= 8 {
        let ((x, a_rest), (y, b_rest)) = (ra.split_at(8), rb.split_at(8));
        for k in 0..8 {
            la[k] += x[k];
            lb[k] += y[k];
        }
        (ra, rb) = (a_rest, b_rest);
    }
    (fold_lanes(la, ra), fold_lanes(lb, rb))
}

/// The 8 lanes added as `((l0 + l1) + (l2 + l3)) + ((l4 + l5) + (l6 + l7))`, then the
/// elements past the last block in order. The lanes pass through `black_box` because,
/// seeing this tree, LLVM otherwise lays the lanes out as the pairs `(l0, l4), (l1, l5), ...`
/// in 2-wide registers so the tree's first level is one vector add, and the loop above pays
/// for it with a shuffle per element (three times the instructions per block in callgrind);
/// behind the barrier the loop keeps the natural lanes in two 4-wide adds per block. The
/// sums are the same bits either way.
#[inline(always)]
pub(super) fn fold_lanes(l: [f64; 8], rest: &[f64]) -> f64 {
    let l = std::hint::black_box(l);
    let s = ((l[0] + l[1]) + (l[2] + l[3])) + ((l[4] + l[5]) + (l[6] + l[7]));
    add_in_order(s, rest)
}

/// `s + rest[0] + rest[1] + ...` in order (fewer than 8 elements): a run of 4 written out,
/// so the usual remainder of 4 takes no loop.
#[inline(always)]
pub(super) fn add_in_order(mut s: f64, mut rest: &[f64]) -> f64 {
    if let Some((four, tail)) = rest.split_first_chunk::<4>() {
        s = (((s + four[0]) + four[1]) + four[2]) + four[3];
        rest = tail;
    }
    for &r in rest {
        s += r;
    }
    s
}

pub(crate) fn first_non_finite(v: &[f64], what: &'static str) -> Option<(usize, &'static str, f64)> {
    v.iter().position(|a| !a.is_finite()).map(|i| (i, what, v[i]))
}
