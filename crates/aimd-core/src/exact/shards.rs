//! Shards of a run's agents and how their integer partials are combined ([`Combine`]): in one
//! process over threads ([`ThreadGroup`]), or over MPI ranks (`aimd-mpi`).

use super::sum::{ExactSum, LIMBS};
use std::ops::Range;
use std::sync::{Arc, Barrier, Mutex};

/// Combines the integer partials of the shards of one run.
///
/// Every shard calls the same methods in the same order with buffers of the same length;
/// each call returns when every shard's buffer holds the element-wise total over all
/// shards. An in-process group ([`ThreadGroup`]) and an MPI communicator (`aimd-mpi`)
/// implement it; a run that is not sharded never calls it.
pub trait Combine: Send + Sync {
    /// Element-wise integer sum over all shards, in place (`MPI_SUM` on `i64`).
    fn sum_i64(&self, buf: &mut [i64]);
    /// Element-wise maximum over all shards, in place (`MPI_MAX` on `f64`; NaN wins).
    fn max_f64(&self, buf: &mut [f64]);

    /// Every shard's `local` values, concatenated in shard order, on shard 0 (`Some`; the
    /// others get `None`): `MPI_Gatherv` to rank 0. `shard` is the caller's index and
    /// `counts[s]` the number of values shard `s` gives (the same `counts` on every shard,
    /// `local.len() == counts[shard]`). The bits arrive unchanged.
    ///
    /// The default sends the values through [`sum_i64`](Self::sum_i64) (each value's bit
    /// pattern from its owner, zeros from the others), so every shard holds a buffer of the
    /// total length for the call; an MPI communicator overrides it with point-to-point
    /// messages to rank 0, so a shard other than 0 never holds more than its own values.
    fn gather_f64(&self, shard: usize, local: &[f64], counts: &[usize]) -> Option<Vec<f64>> {
        let total: usize = counts.iter().sum();
        let start: usize = counts[..shard].iter().sum();
        let mut buf = vec![0i64; total];
        for (b, v) in buf[start..start + local.len()].iter_mut().zip(local) {
            *b = v.to_bits() as i64;
        }
        self.sum_i64(&mut buf);
        (shard == 0).then(|| buf.into_iter().map(|b| f64::from_bits(b as u64)).collect())
    }
}

/// The exact totals of `sums` and of the integer `counts` over every shard of `group`
/// (this process's own when `None`), in place: `sums` then hold the totals.
pub(crate) fn combine_exact(sums: &mut [ExactSum], counts: &mut [i64], group: Option<&dyn Combine>) -> Vec<f64> {
    if let Some(g) = group {
        let mut buf = Vec::with_capacity(sums.len() * LIMBS + counts.len());
        for s in sums.iter_mut() {
            buf.extend_from_slice(s.limbs());
        }
        buf.extend_from_slice(counts);
        g.sum_i64(&mut buf);
        for (k, s) in sums.iter_mut().enumerate() {
            *s = ExactSum::from_limbs(buf[k * LIMBS..(k + 1) * LIMBS].try_into().expect("LIMBS per sum"));
        }
        counts.copy_from_slice(&buf[sums.len() * LIMBS..]);
    }
    sums.iter().map(ExactSum::value).collect()
}

/// A contiguous range of the global agents run by one engine, with the group that combines
/// its partials with the other shards' ([`Engine::new_shard`](crate::Engine::new_shard)).
#[derive(Clone)]
pub struct Shard {
    /// The global agents of this shard; starts on a chunk boundary ([`CHUNK_AGENTS`]).
    pub agents: Range<usize>,
    /// Sums the shards' partials.
    pub group: Arc<dyn Combine>,
}

impl std::fmt::Debug for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Shard")
            .field("agents", &self.agents)
            .finish_non_exhaustive()
    }
}

/// Agents per chunk: the engine updates and sums its agents in chunks of this many (a few
/// tens of KB per array, so a chunk's working set stays in L1/L2), and shards start on
/// multiples of it.
pub const CHUNK_AGENTS: usize = 2048;

/// Splits `n` agents into `parts` contiguous shards on chunk boundaries, as even as the
/// chunks allow (trailing shards are empty when there are fewer chunks than parts).
pub fn shard_ranges(n: usize, parts: usize) -> Vec<Range<usize>> {
    let parts = parts.max(1);
    let chunks = n.div_ceil(CHUNK_AGENTS);
    (0..parts)
        .map(|p| {
            let lo = (chunks * p / parts * CHUNK_AGENTS).min(n);
            let hi = (chunks * (p + 1) / parts * CHUNK_AGENTS).min(n);
            lo..hi
        })
        .collect()
}

/// Shards of one process combined through shared memory: each shard runs on its own
/// thread and [`Combine`] calls meet at a barrier. For tests of sharded runs and for
/// checking that a split gives the same bits as the whole.
pub struct ThreadGroup {
    barrier: Barrier,
    parts: usize,
    ints: Mutex<Vec<i64>>,
    floats: Mutex<Vec<f64>>,
    arrived: Mutex<usize>,
}

impl std::fmt::Debug for ThreadGroup {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ThreadGroup")
            .field("parts", &self.parts)
            .finish_non_exhaustive()
    }
}

impl ThreadGroup {
    /// A group for `parts` shards, each on its own thread.
    pub fn new(parts: usize) -> Arc<Self> {
        Arc::new(Self {
            barrier: Barrier::new(parts),
            parts,
            ints: Mutex::new(Vec::new()),
            floats: Mutex::new(Vec::new()),
            arrived: Mutex::new(0),
        })
    }

    fn all_reduce<T: Copy + Send>(&self, store: &Mutex<Vec<T>>, buf: &mut [T], op: impl Fn(&mut T, T)) {
        // Phase 1: everyone folds its buffer in; the first to arrive sets it.
        {
            let mut acc = store.lock().unwrap_or_else(|e| e.into_inner());
            let mut arrived = self.arrived.lock().unwrap_or_else(|e| e.into_inner());
            if *arrived == 0 {
                acc.clear();
                acc.extend_from_slice(buf);
            } else {
                for (a, &b) in acc.iter_mut().zip(buf.iter()) {
                    op(a, b);
                }
            }
            *arrived += 1;
        }
        self.barrier.wait();
        // Phase 2: everyone reads the total.
        buf.copy_from_slice(&store.lock().unwrap_or_else(|e| e.into_inner())[..buf.len()]);
        if self.barrier.wait().is_leader() {
            *self.arrived.lock().unwrap_or_else(|e| e.into_inner()) = 0;
        }
        self.barrier.wait();
    }
}

impl Combine for ThreadGroup {
    fn sum_i64(&self, buf: &mut [i64]) {
        self.all_reduce(&self.ints, buf, |a, b| *a += b);
    }
    fn max_f64(&self, buf: &mut [f64]) {
        self.all_reduce(&self.floats, buf, |a, b| {
            if b.is_nan() || b > *a {
                *a = b;
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shard_ranges_cover_on_chunk_boundaries() {
        for (n, parts) in [(0, 3), (10, 1), (10, 2), (5 * CHUNK_AGENTS + 7, 3), (9_000, 5)] {
            let r = shard_ranges(n, parts);
            assert_eq!(r.len(), parts);
            assert_eq!(r[0].start, 0);
            assert_eq!(r[parts - 1].end, n);
            for w in r.windows(2) {
                assert_eq!(w[0].end, w[1].start);
            }
            assert!(r.iter().all(|r| r.start % CHUNK_AGENTS == 0 || r.start == n));
        }
    }

    #[test]
    fn thread_group_reduces() {
        let g = ThreadGroup::new(3);
        let out: Vec<(Vec<i64>, Vec<f64>)> = std::thread::scope(|s| {
            let hs: Vec<_> = (0..3)
                .map(|p| {
                    let g = g.clone();
                    s.spawn(move || {
                        let mut last = (Vec::new(), Vec::new());
                        for round in 0..50i64 {
                            let mut a = vec![p as i64 + round, 1];
                            g.sum_i64(&mut a);
                            let mut b = vec![p as f64, -(round as f64)];
                            g.max_f64(&mut b);
                            last = (a, b);
                        }
                        last
                    })
                })
                .collect();
            hs.into_iter().map(|h| h.join().unwrap()).collect()
        });
        for (a, b) in out {
            assert_eq!(a, vec![3 + 3 * 49, 3]);
            assert_eq!(b, vec![2.0, -49.0]);
        }
    }

    #[test]
    fn gather_puts_every_shards_bits_in_shard_order_on_shard_0() {
        let g = ThreadGroup::new(3);
        // Uneven counts, an empty shard, and values whose bits must survive (-0.0, NaN payload).
        let counts = [2usize, 0, 3];
        let values = [
            -0.0,
            1.5,
            f64::from_bits(0x7ff8_0000_0000_0001),
            f64::MIN_POSITIVE,
            -7.25,
        ];
        let out: Vec<Option<Vec<f64>>> = std::thread::scope(|s| {
            let hs: Vec<_> = (0..3)
                .map(|p| {
                    let g = g.clone();
                    s.spawn(move || {
                        let start: usize = counts[..p].iter().sum();
                        g.gather_f64(p, &values[start..start + counts[p]], &counts)
                    })
                })
                .collect();
            hs.into_iter().map(|h| h.join().unwrap()).collect()
        });
        let first = out[0].as_ref().expect("shard 0 gets the values");
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<u64>>();
        assert_eq!(bits(first), bits(&values));
        assert!(out[1].is_none() && out[2].is_none());
    }
}
