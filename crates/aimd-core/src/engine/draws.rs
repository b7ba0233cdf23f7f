//! S-AIMD's random draws, keyed by `(seed, step, agent, resource)`.
//!
//! A counter-based generator: the draw of agent `i` for stream `s = step * m + resource` is
//! the SplitMix64 output function (Steele, Lea and Flood, 2014) applied to the counter
//! `key + (s * 2^32 + i) * gamma`, with `gamma` the golden-ratio increment and `key` mixed
//! from the run's seed. Distinct `(stream, agent)` pairs map to distinct counters, and the
//! output function is a bijection, while agents and streams stay below 2^32 (over 10^9 steps
//! for m = 3). Any chunk of agents produces its own draws, on any thread, and gets exactly the
//! numbers the sequential engine would. One draw costs two multiplications and three
//! shift-xors, several times less than a ChaCha8 block per agent.
//!
//! AVX2 has no 64-bit multiply (each is three 32-bit multiplies, shifts and adds) and no
//! `u64 -> f64` conversion: on a CPU with AVX-512 (DQ and VL) the draws are filled by a copy
//! that uses both instructions on 4-lane (256-bit) vectors, which gives the same bits (integer
//! arithmetic, and a conversion of a 53-bit integer, are exact). With those two instructions
//! a full S-AIMD chunk (2048 agents) computes its draws inside the decrease's loop
//! ([`Stream`], in the AVX-512 copy of that one loop), instead of filling a column of draws
//! and reading it back; shorter chunks fill (in AVX-512) and decrease in AVX2. The other chunk
//! kernels stay in AVX2 (all of them in AVX-512 ran slower at 10^6 agents), and so does the
//! fill+decrease pair on a CPU without AVX-512: the fused loop in AVX2 ran slower there.

/// The golden-ratio increment of SplitMix64.
const GAMMA: u64 = 0x9E37_79B9_7F4A_7C15;

/// The two multipliers of SplitMix64's output function.
const M1: u64 = 0xBF58_476D_1CE4_E5B9;
const M2: u64 = 0x94D0_49BB_1331_11EB;

/// `2^-53`: a draw is its top 53 bits times this.
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
const SCALE: f64 = 1.0 / (1u64 << 53) as f64;

/// The SplitMix64 output function (a bijection of `u64`).
#[inline(always)]
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(M1);
    z = (z ^ (z >> 27)).wrapping_mul(M2);
    z ^ (z >> 31)
}

/// The keyed source of uniform draws for one run.
#[derive(Debug, Clone)]
pub(crate) struct Draws {
    key: u64,
    m: u64,
    /// Set when the CPU has AVX-512 DQ and VL: the draws are filled by [`wide::Fill`].
    #[cfg(target_arch = "x86_64")]
    v4: Option<pulp::x86::V4>,
}

impl Draws {
    pub(crate) fn new(seed: u64, m: usize) -> Self {
        Self {
            key: mix(seed.wrapping_add(GAMMA)),
            m: m as u64,
            #[cfg(target_arch = "x86_64")]
            v4: pulp::x86::V4::try_new(),
        }
    }

    /// Number of streams per step (resources, plus any extra stream a user keyed).
    pub(crate) fn streams(&self) -> usize {
        self.m as usize
    }

    /// Uniform draws in `[0, 1)` (53 random bits each) for agents `first..first+out.len()`,
    /// resource `resource`, step `step`.
    ///
    /// On a CPU with AVX-512 DQ and VL the AVX-512 copy ([`wide::Fill`]) fills `out`, else
    /// [`fill_portable`] (compiled into the caller, so into its AVX2 copy where it has one).
    /// The numbers are exactly those of `(mix(counter) >> 11) as f64 * 2^-53` either way.
    #[inline(always)]
    pub(crate) fn fill_uniform(&self, step: u64, resource: usize, first: usize, out: &mut [f64]) {
        let counter = self.counter(step, resource, first);
        #[cfg(target_arch = "x86_64")]
        if let Some(simd) = self.v4 {
            return simd.vectorize(wide::Fill { simd, counter, out });
        }
        fill_portable(counter, out);
    }

    /// The draws of agents `first..`, resource `resource`, step `step`, computed where they are
    /// compared ([`Stream`]), and the AVX-512 copy to run that loop in; `None` on a CPU
    /// without AVX-512 DQ/VL, where the draws are filled first ([`Draws::fill_uniform`]).
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    pub(crate) fn stream(&self, step: u64, resource: usize, first: usize) -> Option<(pulp::x86::V4, Stream)> {
        let counter = self.counter(step, resource, first);
        self.v4.map(|simd| (simd, Stream { counter }))
    }

    /// [`Draws::stream`] without the AVX-512 copy, on any x86-64 CPU: for the tests, which run
    /// the loop that takes it in the baseline or AVX2 copy (the same operations on each
    /// element), so that a CPU without AVX-512 still checks what the stream computes.
    #[cfg(all(test, target_arch = "x86_64"))]
    pub(crate) fn stream_anywhere(&self, step: u64, resource: usize, first: usize) -> Stream {
        Stream {
            counter: self.counter(step, resource, first),
        }
    }

    /// The counter of agent `first`'s draw in stream `step * m + resource`.
    #[inline(always)]
    fn counter(&self, step: u64, resource: usize, first: usize) -> u64 {
        let stream = step.wrapping_mul(self.m).wrapping_add(resource as u64);
        self.key
            .wrapping_add((stream << 32).wrapping_add(first as u64).wrapping_mul(GAMMA))
    }
}

/// One chunk's draws in one stream as a per-agent [`Param`](crate::engine::kernel::Param): agent `i`'s
/// draw is [`Draws::fill_uniform`]'s `i`-th number, `(mix(counter + i gamma) >> 11) as f64 *
/// 2^-53`, computed inside the decrease's loop instead of written to a column and read back.
/// Only for a loop compiled with AVX-512 DQ (`Draws::stream` hands it out with that copy),
/// which has the 64-bit multiply and the `u64 -> f64` conversion this is written with.
#[cfg(target_arch = "x86_64")]
#[derive(Debug, Clone, Copy)]
pub(crate) struct Stream {
    counter: u64,
}

#[cfg(target_arch = "x86_64")]
impl crate::engine::kernel::Param for Stream {
    #[inline(always)]
    fn at(self, i: usize) -> f64 {
        (mix(self.counter.wrapping_add((i as u64).wrapping_mul(GAMMA))) >> 11) as f64 * SCALE
    }
    #[inline(always)]
    fn span(self, lo: usize, _len: usize) -> Self {
        Stream {
            counter: self.counter.wrapping_add((lo as u64).wrapping_mul(GAMMA)),
        }
    }
}

/// The draws of the counters `counter, counter + gamma, ...` into `out`, in a loop written so
/// that it vectorises on x86-64's baseline SSE2 (and wider where the caller runs with AVX2):
/// the counter advances by an addition instead of a multiplication per agent, and [`unit`]
/// converts without the `u64 -> f64` instruction that SSE2 and AVX2 lack.
#[inline(always)]
fn fill_portable(mut counter: u64, out: &mut [f64]) {
    for u in out.iter_mut() {
        *u = unit(mix(counter));
        counter = counter.wrapping_add(GAMMA);
    }
}

/// The draws in AVX-512 DQ/VL's 64-bit multiply and `u64 -> f64` conversion, 4 lanes at a time.
#[cfg(target_arch = "x86_64")]
mod wide {
    use super::{GAMMA, M1, M2, SCALE};
    use core::arch::x86_64::{__m256d, __m256i};
    use pulp::x86::V4;

    /// [`super::fill_portable`]'s numbers, run by `V4::vectorize` (compiled with AVX-512).
    pub(super) struct Fill<'o> {
        pub simd: V4,
        pub counter: u64,
        pub out: &'o mut [f64],
    }

    /// Constants and the mixing of 4 counters.
    #[derive(Clone, Copy)]
    struct Lanes {
        simd: V4,
        m1: __m256i,
        m2: __m256i,
        scale: __m256d,
    }

    impl Lanes {
        /// `(mix(c) >> 11) as f64 * 2^-53` of each lane: the conversion of a 53-bit integer
        /// and the scaling by a power of two are exact.
        #[inline(always)]
        fn draw(self, c: __m256i) -> [f64; 4] {
            let (avx, avx2, dq) = (self.simd.avx, self.simd.avx2, self.simd.avx512dq);
            let z = avx2._mm256_xor_si256(c, avx2._mm256_srli_epi64::<30>(c));
            let z = dq._mm256_mullo_epi64(z, self.m1);
            let z = avx2._mm256_xor_si256(z, avx2._mm256_srli_epi64::<27>(z));
            let z = dq._mm256_mullo_epi64(z, self.m2);
            let z = avx2._mm256_xor_si256(z, avx2._mm256_srli_epi64::<31>(z));
            let v = dq._mm256_cvtepu64_pd(avx2._mm256_srli_epi64::<11>(z));
            pulp::bytemuck::cast(avx._mm256_mul_pd(v, self.scale))
        }
    }

    impl pulp::NullaryFnOnce for Fill<'_> {
        type Output = ();
        #[inline(always)]
        fn call(self) {
            let Fill { simd, counter, out } = self;
            let (avx, avx2) = (simd.avx, simd.avx2);
            let lanes = Lanes {
                simd,
                m1: avx._mm256_set1_epi64x(M1 as i64),
                m2: avx._mm256_set1_epi64x(M2 as i64),
                scale: avx._mm256_set1_pd(SCALE),
            };
            let at = |k: u64| counter.wrapping_add(GAMMA.wrapping_mul(k)) as i64;
            let mut c = avx._mm256_set_epi64x(at(3), at(2), at(1), at(0));
            let step = avx._mm256_set1_epi64x(GAMMA.wrapping_mul(4) as i64);
            let (blocks, tail) = pulp::as_arrays_mut::<4, f64>(out);
            for b in blocks {
                *b = lanes.draw(c);
                c = avx2._mm256_add_epi64(c, step);
            }
            if !tail.is_empty() {
                let last = lanes.draw(c);
                tail.copy_from_slice(&last[..tail.len()]);
            }
        }
    }
}

/// `(b >> 11) as f64 * 2^-53` exactly, from integer and floating-point operations that SSE2
/// has for two lanes at a time (six per pair of lanes). With `v = b >> 11 = 2h + l`
/// (`h = b >> 12`, 52 bits, and `l` its lowest bit): `1 + h 2^-52` is the double whose
/// mantissa bits are `h`, and `1 - l 2^-53` is the double whose bits are those of 1 minus `l`
/// (`1 - 2^-53` is the double just below 1). Their difference `h 2^-52 + l 2^-53 = v 2^-53`
/// has at most 53 significant bits, so the subtraction gives it exactly.
#[inline(always)]
fn unit(b: u64) -> f64 {
    const ONE: u64 = 0x3FF0_0000_0000_0000;
    let high = f64::from_bits(ONE | (b >> 12));
    let low = f64::from_bits(ONE - ((b >> 11) & 1));
    high - low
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

    /// The AVX-512 copy gives the portable loop's bits, for every length (full 4-lane
    /// blocks and each remainder), counter and offset. Only a CPU with AVX-512 DQ/VL runs
    /// it (this project's development machine does); elsewhere it says so and checks nothing.
    #[test]
    #[cfg(target_arch = "x86_64")]
    fn avx512_copy_gives_the_portable_bits() {
        let Some(simd) = pulp::x86::V4::try_new() else {
            eprintln!("no AVX-512 DQ/VL on this CPU: the AVX-512 copy of the draws is not checked");
            return;
        };
        let d = Draws::new(17, 3);
        assert!(d.v4.is_some());
        let mut checked = 0;
        for (step, resource, first) in [(0, 0, 0), (11, 2, 5), (u64::MAX, 3, 1 << 31), (1 << 40, 1, 12_345)] {
            for len in (0..=13).chain([60, 2048, 2051]) {
                let counter = d.counter(step, resource, first);
                let mut want = vec![f64::NAN; len];
                fill_portable(counter, &mut want);
                let mut got = vec![f64::NAN; len];
                simd.vectorize(wide::Fill {
                    simd,
                    counter,
                    out: &mut got,
                });
                let (w, g): (Vec<u64>, Vec<u64>) = (
                    want.iter().map(|u| u.to_bits()).collect(),
                    got.iter().map(|u| u.to_bits()).collect(),
                );
                assert_eq!(w, g, "step {step}, resource {resource}, first {first}, {len} draws");
                // And `fill_uniform` takes that copy: the same bits through the public path.
                let mut through = vec![f64::NAN; len];
                d.fill_uniform(step, resource, first, &mut through);
                assert!(through.iter().zip(&want).all(|(a, b)| a.to_bits() == b.to_bits()));
                checked += len;
            }
        }
        assert!(checked > 4 * 4000);
    }

    #[test]
    fn conversion_is_the_exact_scaling() {
        // The edges (0, the largest 53-bit value, single bits, the low bit alone) and 10^5
        // mixed values: `unit` must give the bits of `(b >> 11) as f64 * 2^-53`.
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
