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
    ///
    /// The loop is written so that it vectorises on x86-64's baseline SSE2 (and wider where
    /// the caller runs with AVX2): the counter advances by an addition instead of a
    /// multiplication per agent, and [`unit`] converts without the `u64 -> f64` instruction
    /// that SSE2 lacks. The numbers are exactly those of `(mix(counter) >> 11) as f64 * 2^-53`.
    #[inline(always)]
    pub(crate) fn fill_uniform(&self, step: u64, resource: usize, first: usize, out: &mut [f64]) {
        let stream = step.wrapping_mul(self.m).wrapping_add(resource as u64);
        let mut counter = self
            .key
            .wrapping_add((stream << 32).wrapping_add(first as u64).wrapping_mul(GAMMA));
        for u in out.iter_mut() {
            *u = unit(mix(counter));
            counter = counter.wrapping_add(GAMMA);
        }
    }
}

/// `(b >> 11) as f64 * 2^-53` exactly, from integer and floating-point operations that SSE2
/// has for two lanes at a time. With `v = b >> 11 = 2h + l` (`h = b >> 12`, 52 bits, and `l`
/// its lowest bit): `1 + h 2^-52` is the double whose mantissa bits are `h`, so subtracting 1
/// gives `h 2^-52` exactly (both operands lie in `[1, 2)`); `l 2^-53` is `2^-53` or `+0`,
/// selected by a mask; and their sum `v 2^-53` has at most 53 significant bits, so the
/// addition is exact too.
#[inline(always)]
fn unit(b: u64) -> f64 {
    const ONE: u64 = 0x3FF0_0000_0000_0000;
    /// The bits of `2^-53`.
    const HALF_ULP: u64 = 0x3CA0_0000_0000_0000;
    let high = f64::from_bits(ONE | (b >> 12)) - 1.0;
    let low = f64::from_bits(0u64.wrapping_sub((b >> 11) & 1) & HALF_ULP);
    high + low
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
    fn conversion_is_the_exact_scaling() {
        // The edges (0, the largest 53-bit value, single bits, the low bit alone) and 10^5
        // mixed values: `unit` must give the bits of `(b >> 11) as f64 * 2^-53`.
        const SCALE: f64 = 1.0 / (1u64 << 53) as f64;
        let edges = [
            0,
            u64::MAX,
            1 << 11,
            1 << 12,
            (1 << 12) - 1,
            1 << 63,
            (1 << 63) | (1 << 11),
        ];
        let mixed = (0..100_000u64).map(|i| mix(i.wrapping_mul(GAMMA)));
        for b in edges.into_iter().chain(mixed) {
            let want = (b >> 11) as f64 * SCALE;
            assert_eq!(unit(b).to_bits(), want.to_bits(), "b = {b:#x}");
        }
        assert_eq!(unit(u64::MAX), 1.0 - SCALE);
        assert_eq!(unit(1 << 11), SCALE);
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
