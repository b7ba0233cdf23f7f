//! S-AIMD's random draws, keyed by `(seed, step, agent, resource)`.
//!
//! ChaCha8 is a counter-mode generator: the run's seed is the key, `(step, resource)`
//! selects the stream and the agent selects the position in it. Any chunk of agents can
//! therefore produce its own draws, on any thread, and get exactly the numbers the
//! sequential engine would.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::cell::RefCell;

thread_local! {
    static BITS: RefCell<Vec<u64>> = const { RefCell::new(Vec::new()) };
}

/// The keyed source of uniform draws for one run.
#[derive(Debug, Clone)]
pub(crate) struct Draws {
    base: ChaCha8Rng,
    m: u64,
}

impl Draws {
    pub(crate) fn new(seed: u64, m: usize) -> Self {
        Self {
            base: ChaCha8Rng::seed_from_u64(seed),
            m: m as u64,
        }
    }

    /// Number of streams per step (resources, plus any extra stream a user keyed).
    pub(crate) fn streams(&self) -> usize {
        self.m as usize
    }

    /// Uniform draws in `[0, 1)` (53 random bits each) for agents `first..first+out.len()`,
    /// resource `resource`, step `step`.
    pub(crate) fn fill_uniform(&self, step: u64, resource: usize, first: usize, out: &mut [f64]) {
        const SCALE: f64 = 1.0 / (1u64 << 53) as f64;
        let mut rng = self.base.clone();
        rng.set_stream(step.wrapping_mul(self.m).wrapping_add(resource as u64));
        rng.set_word_pos(2 * first as u128);
        BITS.with_borrow_mut(|bits| {
            if bits.len() < out.len() {
                bits.resize(out.len(), 0); // once per thread and chunk size
            }
            let bits = &mut bits[..out.len()];
            // Whole ChaCha blocks straight into the buffer: several times faster than
            // one `next_u64` call per agent.
            rng.fill(bits);
            for (u, &b) in out.iter_mut().zip(bits.iter()) {
                *u = (b >> 11) as f64 * SCALE;
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keyed_not_sequential() {
        let d = Draws::new(42, 3);
        let mut all = vec![0.0; 100];
        d.fill_uniform(7, 1, 0, &mut all);
        let mut part = vec![0.0; 30];
        d.fill_uniform(7, 1, 50, &mut part);
        assert_eq!(&all[50..80], &part[..]);
        let mut other = vec![0.0; 100];
        d.fill_uniform(7, 2, 0, &mut other);
        assert_ne!(all, other);
        d.fill_uniform(8, 1, 0, &mut other);
        assert_ne!(all, other);
        assert!(all.iter().all(|u| (0.0..1.0).contains(u)));
        let mean = all.iter().sum::<f64>() / 100.0;
        assert!((mean - 0.5).abs() < 0.15, "{mean}");
    }
}
