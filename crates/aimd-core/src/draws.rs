//! S-AIMD's random draws, keyed by `(seed, step, agent, resource)`.
//!
//! A counter-based generator: the draw of agent `i` for stream `s = step * m + resource` is
//! the SplitMix64 output function (Steele, Lea and Flood, 2014) applied to the counter
//! `key + (s * 2^32 + i) * gamma`, with `gamma` the golden-ratio increment and `key` mixed
//! from the run's seed. Distinct `(stream, agent)` pairs map to distinct counters, and the
//! output function is a bijection, while agents and streams stay below 2^32 (over 10^9 steps
//! for m = 3). Any chunk of agents produces its own draws, on any thread, and gets exactly the
//! numbers the sequential engine would. One draw costs two multiplications and three
//! shift-xors, several times less than the ChaCha8 block per agent used before.

/// The golden-ratio increment of SplitMix64.
const GAMMA: u64 = 0x9E37_79B9_7F4A_7C15;

/// The SplitMix64 output function (a bijection of `u64`).
#[inline(always)]
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The keyed source of uniform draws for one run.
#[derive(Debug, Clone)]
pub(crate) struct Draws {
    key: u64,
    m: u64,
}

impl Draws {
    pub(crate) fn new(seed: u64, m: usize) -> Self {
        Self {
            key: mix(seed.wrapping_add(GAMMA)),
            m: m as u64,
        }
    }

    /// Number of streams per step (resources, plus any extra stream a user keyed).
    pub(crate) fn streams(&self) -> usize {
        self.m as usize
    }

    /// Uniform draws in `[0, 1)` (53 random bits each) for agents `first..first+out.len()`,
    /// resource `resource`, step `step`.
    #[inline]
    pub(crate) fn fill_uniform(&self, step: u64, resource: usize, first: usize, out: &mut [f64]) {
        const SCALE: f64 = 1.0 / (1u64 << 53) as f64;
        let stream = step.wrapping_mul(self.m).wrapping_add(resource as u64);
        let base = self
            .key
            .wrapping_add((stream << 32).wrapping_add(first as u64).wrapping_mul(GAMMA));
        for (i, u) in out.iter_mut().enumerate() {
            let b = mix(base.wrapping_add((i as u64).wrapping_mul(GAMMA)));
            *u = (b >> 11) as f64 * SCALE;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Pearson correlation of two equally long samples.
    fn correlation(a: &[f64], b: &[f64]) -> f64 {
        let n = a.len() as f64;
        let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
        let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
        let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
        let vb: f64 = b.iter().map(|y| (y - mb).powi(2)).sum();
        cov / (va * vb).sqrt()
    }

    #[test]
    fn uniform_and_uncorrelated() {
        // 10^5 draws: a chi-square over 20 bins (19 degrees of freedom, 0.1% critical value
        // 43.8) and correlations within 4.5 standard errors (1/sqrt(n)) of 0.
        let n = 100_000;
        let d = Draws::new(3, 3);
        let mut a = vec![0.0; n];
        d.fill_uniform(11, 0, 0, &mut a);
        let mut bins = [0usize; 20];
        for &u in &a {
            bins[(u * 20.0) as usize] += 1;
        }
        let e = n as f64 / 20.0;
        let chi2: f64 = bins.iter().map(|&c| (c as f64 - e).powi(2) / e).sum();
        assert!(chi2 < 43.8, "chi-square {chi2}: {bins:?}");
        let bound = 4.5 / (n as f64).sqrt();
        let neighbours = correlation(&a[..n - 1], &a[1..]);
        assert!(neighbours.abs() < bound, "agent i against i+1: {neighbours}");
        for (step, resource, seed) in [(12, 0, 3), (11, 1, 3), (11, 0, 4)] {
            let mut b = vec![0.0; n];
            Draws::new(seed, 3).fill_uniform(step, resource, 0, &mut b);
            let r = correlation(&a, &b);
            assert!(r.abs() < bound, "step {step}, resource {resource}, seed {seed}: {r}");
        }
        let mut bits: Vec<u64> = a.iter().map(|u| u.to_bits()).collect();
        bits.sort_unstable();
        bits.dedup();
        assert_eq!(bits.len(), n, "no repeated draw among 10^5");
    }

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
