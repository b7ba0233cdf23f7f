//! The sliding-window mean, kept without subtraction so that it can never leave the range
//! of the demands in its window.
//!
//! A running sum `sum += x(k) - x(k-W)` loses its cancellation: after a large demand leaves
//! the window the sum keeps its rounding error, and the mean of non-negative demands can
//! come out negative (and `x^0.5` of it NaN). Instead the window is split, as in
//! the two-stack queue, into
//!
//! * an *old part*: the samples that were in the window at the last *anchor* step (every
//!   `W` steps, when the ring buffer holds exactly the last `W` samples in order) and have
//!   not left it yet. At the anchor the buffer is turned, in place, into *suffix means*
//!   (slot `s` holds the mean of slots `s..W`), so the old part's mean is one read;
//! * a *new part*: the samples since the anchor, whose running mean is updated as each
//!   arrives; their raw values overwrite the slots the old part no longer needs.
//!
//! Every mean here is a [`merge`] of two means, which lies between them by construction;
//! by induction every mean lies between the smallest and the largest sample it covers, and
//! no sample is ever subtracted. Anchoring costs `O(W)` per agent every `W` steps: `O(1)`
//! per step, like the running sum it replaces.
//!
//! Agents that join late have fewer samples (their own life, `x(born) = 0` first): slots
//! from before their birth are skipped at the anchor.

use crate::engine::churn::Churn;
use crate::engine::kernel::{CHUNK, Clock, SharedClock};
use crate::engine::workers::Workers;
use rayon::prelude::*;

/// The mean of two groups of samples from their means `ma`, `mb` and sizes `na`, `nb`:
/// `ma + (mb - ma) nb/(na + nb)`, kept between `ma` and `mb` (the rounding of the
/// interpolation could step past them). An empty group contributes nothing, whatever its
/// stored mean.
#[inline(always)]
pub(crate) fn merge(ma: f64, na: f64, mb: f64, nb: f64) -> f64 {
    if na <= 0.0 {
        return mb;
    }
    if nb <= 0.0 {
        return ma;
    }
    let m = ma + (mb - ma) * (nb / (na + nb));
    m.max(ma.min(mb)).min(ma.max(mb))
}

/// The window's memory for all agents and resources.
///
/// Resource `j`'s history is `n * W` values in blocks of [`CHUNK`] agents (the engine's
/// chunks), each block slot-major: agent `i` of a block of `len` agents, slot `s`, at
/// `s * len + i`. A chunk's whole window is contiguous, so chunks are updated in parallel.
#[derive(Debug, Clone)]
pub(crate) struct WindowState {
    w: usize,
    n: usize,
    hist: Vec<f64>,
    /// The new part's running mean per agent, column-major `n x m`.
    back: Vec<f64>,
}

impl WindowState {
    /// The memory of a `w`-step window (`w >= 1`) over `n x m` cells, all at `x(0) = 0`.
    pub fn new(n: usize, m: usize, w: usize) -> Self {
        Self {
            w,
            n,
            hist: vec![0.0; m * w * n],
            back: vec![0.0; n * m],
        }
    }

    /// Window length `W`.
    pub fn len(&self) -> usize {
        self.w
    }

    /// Resource `j`'s history blocks and new-part means.
    pub fn column(&mut self, j: usize) -> (&mut [f64], &mut [f64]) {
        let (n, w) = (self.n, self.w);
        (
            &mut self.hist[j * n * w..(j + 1) * n * w],
            &mut self.back[j * n..(j + 1) * n],
        )
    }

    /// Agent `i` (re)joins at step `k` with `x(k) = 0`: a window holding that one sample.
    pub fn restart(&mut self, i: usize, j: usize, k: u64) {
        let (n, w) = (self.n, self.w);
        let c = i / CHUNK;
        let len = CHUNK.min(n - c * CHUNK);
        let block = j * n * w + c * CHUNK * w;
        let slot = (k % w as u64) as usize;
        self.back[j * n + i] = 0.0;
        if slot == w - 1 {
            // `k` is an anchor step, passed while the agent was away: the suffix means of a
            // window whose only sample is the last slot's are all that sample.
            for s in 0..w {
                self.hist[block + s * len + i % CHUNK] = 0.0;
            }
        } else {
            self.hist[block + slot * len + i % CHUNK] = 0.0;
        }
    }
}

impl WindowState {
    /// Sets the sliding-window averages `xbar` of resource `j` (the engine's `n` agents) from
    /// the demands `x` just computed in the step from `k` to `k + 1`, chunk by chunk.
    pub fn pass(&mut self, j: usize, k: u64, x: &[f64], xbar: &mut [f64], churn: Option<&Churn>, workers: &Workers) {
        let n = x.len();
        let w = self.len();
        let slot = ((k + 1) % w as u64) as usize;
        let (hist, back) = self.column(j);
        let clock = SharedClock::at_step(k);
        let one = |c: usize, x: &[f64], xbar: &mut [f64], back: &mut [f64], hist: &mut [f64]| match churn {
            None => update(x, xbar, back, hist, w, slot, clock),
            Some(ch) => update(x, xbar, back, hist, w, slot, ch.clock(k, c * CHUNK, x.len())),
        };
        // A chunk's whole window is one contiguous block of its history.
        let block = CHUNK * w;
        let work = || {
            x.par_chunks(CHUNK)
                .zip(xbar.par_chunks_mut(CHUNK))
                .zip(back.par_chunks_mut(CHUNK))
                .zip(hist.par_chunks_mut(block))
                .enumerate()
                .for_each(|(c, (((x, a), b), h))| one(c, x, a, b, h));
        };
        if Workers::parallel(n) {
            workers.install(work)
        } else {
            for (c, (((x, a), b), h)) in x
                .chunks(CHUNK)
                .zip(xbar.chunks_mut(CHUNK))
                .zip(back.chunks_mut(CHUNK))
                .zip(hist.chunks_mut(block))
                .enumerate()
            {
                one(c, x, a, b, h);
            }
        }
    }
}

/// The sliding-window averages of one chunk (`x.len()` agents) of one resource after its
/// demands moved to `x(t)`, `t = k + 1`: stores the new samples in `slot = t mod W` of the
/// chunk's history block `hist`, updates the new-part means `back` and sets `xbar`.
#[inline]
pub(crate) fn update<C: Clock>(
    x: &[f64],
    xbar: &mut [f64],
    back: &mut [f64],
    hist: &mut [f64],
    w: usize,
    slot: usize,
    clock: C,
) {
    let len = x.len();
    let (wf, r) = (w as f64, (slot + 1) as f64);
    for i in 0..len {
        if !clock.active(i) {
            continue;
        }
        // Samples of the agent's life so far, x(born..=t): age + 2 of them.
        let (_, life) = clock.factors(i);
        // New part: samples since the last anchor (slot 0 holds the first of them).
        let nb = life.min(r);
        back[i] = merge(back[i], nb - 1.0, x[i], 1.0);
        hist[slot * len + i] = x[i];
        if slot + 1 < w {
            // Old part: slots slot+1.. still in the window and of the agent's life.
            let na = (life.min(wf) - r).max(0.0);
            let old = hist[(slot + 1) * len + i];
            xbar[i] = merge(old, na, back[i], nb);
        }
    }
    if slot + 1 == w {
        anchor(xbar, hist, w, clock);
    }
}

/// At an anchor step the chunk's history holds the last `W` samples in slot order: turns
/// it into suffix means (slot `s`: mean of slots `s..W` of the agent's life; earlier slots
/// copy the first of its life's) and sets `xbar` to the whole window's mean.
fn anchor<C: Clock>(xbar: &mut [f64], hist: &mut [f64], w: usize, clock: C) {
    let len = xbar.len();
    let wf = w as f64;
    for s in (0..w - 1).rev() {
        let after = (w - 1 - s) as f64;
        let (row, next) = hist[s * len..(s + 2) * len].split_at_mut(len);
        for i in 0..len {
            if !clock.active(i) {
                continue;
            }
            let (_, life) = clock.factors(i);
            // Slot s is of the agent's life if it is among its last min(life, W) samples.
            row[i] = if wf - (s as f64) <= life {
                merge(row[i], 1.0, next[i], after)
            } else {
                next[i]
            };
        }
    }
    for i in 0..len {
        if clock.active(i) {
            xbar[i] = hist[i];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn merge_stays_between_the_means_and_ignores_empty_groups() {
        assert_eq!(merge(0.1, 2.0, 0.1, 1.0), 0.1);
        assert_eq!(merge(f64::MAX, 0.0, 3.0, 4.0), 3.0);
        assert_eq!(merge(3.0, 4.0, f64::MAX, 0.0), 3.0);
        assert_eq!(merge(1.0, 1.0, 3.0, 1.0), 2.0);
        let (a, b) = (1e-300, 1e300);
        let m = merge(a, 1e15, b, 1.0);
        assert!((a..=b).contains(&m));
    }
}
