//! `x^e` over slices for an exponent shared by the whole slice, so that the common small
//! integer powers compile to straight multiplications the compiler can vectorise.

/// An exponent, classified once so the inner loops need no per-element branching.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Exponent {
    /// A non-negative integer power.
    Int(u32),
    /// Any other real power (uses `powf`).
    Real(f64),
}

impl Exponent {
    pub(crate) fn of(e: f64) -> Self {
        if e >= 0.0 && e == e.trunc() && e <= 64.0 {
            Exponent::Int(e as u32)
        } else {
            Exponent::Real(e)
        }
    }

    /// `x^e` for one value.
    #[inline]
    pub(crate) fn pow(self, x: f64) -> f64 {
        match self {
            Exponent::Int(k) => powi(x, k),
            Exponent::Real(e) => x.powf(e),
        }
    }
}

/// `x^k` for an integer `k`, with the small powers as straight multiplications.
#[inline(always)]
pub(crate) fn powi(x: f64, k: u32) -> f64 {
    match k {
        0 => 1.0,
        1 => x,
        2 => x * x,
        3 => x * x * x,
        4 => {
            let x2 = x * x;
            x2 * x2
        }
        5 => {
            let x2 = x * x;
            x2 * x2 * x
        }
        6 => {
            let x3 = x * x * x;
            x3 * x3
        }
        7 => {
            let x3 = x * x * x;
            x3 * x3 * x
        }
        8 => {
            let x2 = x * x;
            let x4 = x2 * x2;
            x4 * x4
        }
        _ => x.powi(k as i32),
    }
}

/// Entries of a [`Coded`] table: a code field of at most 9 bits.
pub(crate) const CODE_TABLE: usize = 512;

/// Per-agent coefficients a kernel reads: stored one per agent, or looked up.
pub(crate) trait Coef: Copy {
    /// The coefficient of agent `i` (from the first agent of the view).
    fn at(self, i: usize) -> f64;
    /// The first `n` agents only, so that indexing in a loop of `n` needs no bounds check.
    fn head(self, n: usize) -> Self;
}

impl Coef for &[f64] {
    #[inline(always)]
    fn at(self, i: usize) -> f64 {
        self[i]
    }
    #[inline(always)]
    fn head(self, n: usize) -> Self {
        &self[..n]
    }
}

/// Coefficients looked up from a compact code per agent: agent `i`'s coefficient is
/// `table[code_index(codes[i], shift, mask, low)]` (a family's slots share one code per
/// agent and read their own field of it; the tables are a few KB, so they stay in L1).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Coded<'a> {
    pub codes: &'a [u32],
    pub table: &'a [f64; CODE_TABLE],
    pub shift: u32,
    pub mask: u32,
    pub low: u32,
}

/// The table index of `code` for a field `(code >> shift) & mask` or-ed with the code's own
/// bits `low` (the tourist type, which every slot's field needs beside its coefficient),
/// made provably below [`CODE_TABLE`] by a last mask (no bounds check).
#[inline(always)]
pub(crate) fn code_index(code: u32, shift: u32, mask: u32, low: u32) -> usize {
    (((code >> shift) & mask) | (code & low)) as usize & (CODE_TABLE - 1)
}

impl Coef for Coded<'_> {
    #[inline(always)]
    fn at(self, i: usize) -> f64 {
        self.table[code_index(self.codes[i], self.shift, self.mask, self.low)]
    }
    #[inline(always)]
    fn head(self, n: usize) -> Self {
        Self {
            codes: &self.codes[..n],
            ..self
        }
    }
}

/// The coefficients of one slot for a range of agents, either storage; the kernels below
/// dispatch on it once per slot loop, never per agent.
#[derive(Debug, Clone, Copy)]
pub(crate) enum CoefView<'a> {
    Dense(&'a [f64]),
    Coded(Coded<'a>),
}

impl CoefView<'_> {
    /// The coefficient of agent `i` of the view.
    #[inline]
    pub(crate) fn at(self, i: usize) -> f64 {
        match self {
            CoefView::Dense(c) => c[i],
            CoefView::Coded(c) => c.at(i),
        }
    }

    /// Number of agents in the view.
    #[inline]
    pub(crate) fn len(self) -> usize {
        match self {
            CoefView::Dense(c) => c.len(),
            CoefView::Coded(c) => c.codes.len(),
        }
    }
}

/// `out[i] += scale * coef[i] * x[i]^e`, with one loop per exponent class.
#[inline]
pub(crate) fn add_scaled_powers(e: Exponent, scale: f64, coef: CoefView<'_>, x: &[f64], out: &mut [f64]) {
    match coef {
        CoefView::Dense(c) => scaled_powers::<true, _>(e, scale, c, x, out),
        CoefView::Coded(c) => scaled_powers::<true, _>(e, scale, c, x, out),
    }
}

/// `out[i] = scale * coef[i] * x[i]^e`: the first term of a sum, written without first
/// zeroing `out` (one pass less; `0 + t` is `t` but for the sign of a zero term, which no
/// use of a ratio can tell apart).
#[inline]
pub(crate) fn set_scaled_powers(e: Exponent, scale: f64, coef: CoefView<'_>, x: &[f64], out: &mut [f64]) {
    match coef {
        CoefView::Dense(c) => scaled_powers::<false, _>(e, scale, c, x, out),
        CoefView::Coded(c) => scaled_powers::<false, _>(e, scale, c, x, out),
    }
}

#[inline(always)]
fn scaled_powers<const ADD: bool, C: Coef>(e: Exponent, scale: f64, coef: C, x: &[f64], out: &mut [f64]) {
    let n = out.len();
    let (coef, x) = (coef.head(n), &x[..n]);
    macro_rules! lp {
        ($f:expr) => {
            for i in 0..n {
                let t = scale * coef.at(i) * $f(x[i]);
                out[i] = if ADD { out[i] + t } else { t };
            }
        };
    }
    match e {
        Exponent::Int(0) => lp!(|_x: f64| 1.0),
        Exponent::Int(1) => lp!(|x: f64| x),
        Exponent::Int(2) => lp!(|x: f64| powi(x, 2)),
        Exponent::Int(3) => lp!(|x: f64| powi(x, 3)),
        Exponent::Int(4) => lp!(|x: f64| powi(x, 4)),
        Exponent::Int(5) => lp!(|x: f64| powi(x, 5)),
        Exponent::Int(6) => lp!(|x: f64| powi(x, 6)),
        Exponent::Int(7) => lp!(|x: f64| powi(x, 7)),
        Exponent::Int(8) => lp!(|x: f64| powi(x, 8)),
        Exponent::Int(k) => lp!(|x: f64| powi(x, k)),
        Exponent::Real(r) => lp!(|x: f64| x.powf(r)),
    }
}

/// Whether [`fused_ratio`] has a kernel for these ratio exponents (those of the tourist
/// costs: powers 2, 4, 6 and 2, 4, 8).
pub(crate) fn has_fused_ratio(exps: [u32; 3]) -> bool {
    matches!(exps, [0, 2, 4] | [0, 2, 6])
}

/// A coded slot's `power * coefficient` as a product: `mult[code & 3] * digit`, where
/// `digit = (code >> pos) & mask` is a small integer field of the agent's code and the two
/// low bits of the code pick one of four multipliers (the tourist type). Built only where
/// the product is, for every value of the field, the very `f64` the slot's table gives
/// (`FusedRatio::of` checks them all): then it is that value's bits however it is computed,
/// since both factors and the product are exact.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Factor {
    pub pos: u32,
    pub mask: u32,
    pub mult: [f64; 4],
    /// `mult[t] * 2^-pos`, exact: what the AVX2 copy multiplies the field by while it is
    /// still at bit `pos` (see [`Factor::at`]).
    pub scaled: [f64; 4],
}

impl Factor {
    /// The product for one code.
    #[inline(always)]
    pub(crate) fn at(self, code: u32) -> f64 {
        self.mult[(code & 3) as usize] * f64::from((code >> self.pos) & self.mask)
    }
}

/// Which of a fused resource's three slots multiply the same field of the code, so that
/// it is converted once ([`wide::Ratio`]'s `D1`, `D2`: the slot whose conversion slots 1
/// and 2 reuse, their own where `D1 = 1`, `D2 = 2`). The general pattern converts three
/// fields and is right for any slots.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Fields {
    /// One field for all three slots (`D1 = D2 = 0`).
    One,
    /// Slots 0 and 1 share one, slot 2 has its own (`D1 = 0, D2 = 2`).
    TwoLast,
    /// Each slot its own (`D1 = 1, D2 = 2`).
    Three,
}

impl Fields {
    /// The most sharing `factors` allow.
    pub(crate) fn of(factors: &[Factor; 3]) -> Self {
        let field = |f: &Factor| (f.pos, f.mask);
        let [a, b, c] = factors.map(|f| field(&f));
        if a == b && b == c {
            Fields::One
        } else if a == b {
            Fields::TwoLast
        } else {
            Fields::Three
        }
    }
}

/// `out[i] = r0 + r1 x^2 + r2 x^e2` (`e2 = exps[2]`, 4 or 6), `r_s` agent `i`'s
/// [`Factor::at`] of slot `s`, summed left to right: the loops of [`set_scaled_powers`] and
/// [`add_scaled_powers`] over three slots in one pass, with the same roundings (`r_s` is
/// the `power_s * coef_s` those loops form first, and `r0 * x^0` is `r0`). On a CPU with
/// AVX2 (`v3`) the products are formed in registers ([`wide::Ratio`]): the two low bits of
/// four codes pick each slot's multipliers by one permute, and each field becomes an
/// `f64` by two bit operations and a subtraction, with no load per agent beyond its code
/// and `x`. Exponents without a kernel ([`has_fused_ratio`]) are a bug and panic. Inlined
/// into each instruction-set copy of the chunk (`chunk.rs`).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(crate) fn fused_ratio(
    exps: [u32; 3],
    factors: &[Factor; 3],
    fields: Fields,
    #[cfg(target_arch = "x86_64")] v3: Option<pulp::x86::V3>,
    codes: &[u32],
    x: &[f64],
    out: &mut [f64],
) {
    let n = out.len();
    let (codes, x) = (&codes[..n], &x[..n]);
    #[cfg(target_arch = "x86_64")]
    if let Some(simd) = v3 {
        macro_rules! wide {
            ($e2:literal, $d1:literal, $d2:literal) => {
                simd.vectorize(wide::Ratio::<$e2, $d1, $d2> {
                    simd,
                    factors,
                    codes,
                    x,
                    out,
                })
            };
        }
        return match (exps, fields) {
            ([0, 2, 4], Fields::One) => wide!(4, 0, 0),
            ([0, 2, 4], Fields::TwoLast) => wide!(4, 0, 2),
            ([0, 2, 4], Fields::Three) => wide!(4, 1, 2),
            ([0, 2, 6], Fields::One) => wide!(6, 0, 0),
            ([0, 2, 6], Fields::TwoLast) => wide!(6, 0, 2),
            ([0, 2, 6], Fields::Three) => wide!(6, 1, 2),
            _ => unreachable!("no fused kernel for the exponents {exps:?}"),
        };
    }
    let _ = fields;
    match exps {
        [0, 2, 4] => factored::<4>(factors, codes, x, out),
        [0, 2, 6] => factored::<6>(factors, codes, x, out),
        _ => unreachable!("no fused kernel for the exponents {exps:?}"),
    }
}

/// One agent's `r0 + r1 x^2 + r2 x^E2` from its code.
#[inline(always)]
fn factored_one<const E2: u32>(f: &[Factor; 3], code: u32, x: f64) -> f64 {
    let t = f[0].at(code);
    let t = t + f[1].at(code) * powi(x, 2);
    t + f[2].at(code) * powi(x, E2)
}

/// [`fused_ratio`] one agent at a time (the baseline copy, and the agents past the last
/// block of four).
#[inline(always)]
fn factored<const E2: u32>(f: &[Factor; 3], codes: &[u32], x: &[f64], out: &mut [f64]) {
    for ((o, &c), &x) in out.iter_mut().zip(codes).zip(x) {
        *o = factored_one::<E2>(f, c, x);
    }
}

/// [`fused_ratio`] in AVX2, four agents at a time.
#[cfg(target_arch = "x86_64")]
mod wide {
    use super::{Factor, factored};
    use core::arch::x86_64::{__m256, __m256d, __m256i};
    use pulp::x86::V3;

    /// `2^52` and its bits: a field `v` at bit `pos` or-ed into them is the double
    /// `2^52 + v 2^pos` (for `v 2^pos < 2^52`), so subtracting `2^52` gives `v 2^pos` exactly.
    const MAGIC: u64 = 0x4330_0000_0000_0000;

    pub(super) struct Ratio<'a, const E2: u32, const D1: usize, const D2: usize> {
        pub simd: V3,
        pub factors: &'a [Factor; 3],
        pub codes: &'a [u32],
        pub x: &'a [f64],
        pub out: &'a mut [f64],
    }

    /// The loop's constants: each slot's four scaled multipliers as the eight 32-bit halves a
    /// permute picks from, its field's bits in a 64-bit lane, and `2^52`. A struct with
    /// inlined methods, not closures: a closure called twice stayed out of line, compiled
    /// without AVX2, with every intrinsic a call.
    #[derive(Clone, Copy)]
    struct Lanes {
        simd: V3,
        table: [__m256; 3],
        bits: [__m256i; 3],
        magic_bits: __m256i,
        magic: __m256d,
        high_one: __m256i,
    }

    impl Lanes {
        #[inline(always)]
        fn new(simd: V3, factors: &[Factor; 3]) -> Self {
            let avx = simd.avx;
            Self {
                simd,
                table: factors.map(|f| pulp::bytemuck::cast(f.scaled)),
                bits: factors.map(|f| pulp::bytemuck::cast([u64::from(f.mask) << f.pos; 4])),
                magic_bits: avx._mm256_set1_epi64x(MAGIC as i64),
                magic: avx._mm256_set1_pd(f64::from_bits(MAGIC)),
                high_one: avx._mm256_set1_epi64x(1 << 32),
            }
        }

        /// Field `k` of the codes `c` (64-bit lanes) as doubles, still scaled by `2^pos`.
        #[inline(always)]
        fn field(self, c: __m256i, k: usize) -> __m256d {
            let (avx, avx2) = (self.simd.avx, self.simd.avx2);
            let v = avx2._mm256_or_si256(avx2._mm256_and_si256(c, self.bits[k]), self.magic_bits);
            avx._mm256_sub_pd(avx._mm256_castsi256_pd(v), self.magic)
        }

        /// Slot `s`'s multipliers of the types the permute index `idx` holds.
        #[inline(always)]
        fn mult(self, idx: __m256i, s: usize) -> __m256d {
            let (avx, avx2) = (self.simd.avx, self.simd.avx2);
            avx._mm256_castps_pd(avx2._mm256_permutevar8x32_ps(self.table[s], idx))
        }

        /// The ratios of four agents.
        #[inline(always)]
        fn four<const E2: u32, const D1: usize, const D2: usize>(self, c: &[u32; 4], x: &[f64; 4]) -> [f64; 4] {
            let (avx, avx2) = (self.simd.avx, self.simd.avx2);
            let c = avx2._mm256_cvtepu32_epi64(pulp::bytemuck::cast(*c));
            // The multiplier of type `t` is the halves `2t` and `2t + 1` of a table: `t` is
            // the code's two low bits, so `code << 1` has `2t` in its three low bits (a
            // permute reads three bits of each half), copied to the high half, which the 1
            // makes `2t + 1`.
            let idx = avx2._mm256_or_si256(
                avx2._mm256_shuffle_epi32::<0b10_10_00_00>(avx2._mm256_slli_epi64::<1>(c)),
                self.high_one,
            );
            let f0 = self.field(c, 0);
            let f1 = if D1 == 0 { f0 } else { self.field(c, 1) };
            let f2 = match D2 {
                0 => f0,
                1 => f1,
                _ => self.field(c, 2),
            };
            let r0 = avx._mm256_mul_pd(self.mult(idx, 0), f0);
            let r1 = avx._mm256_mul_pd(self.mult(idx, 1), f1);
            let r2 = avx._mm256_mul_pd(self.mult(idx, 2), f2);
            let x: __m256d = pulp::bytemuck::cast(*x);
            let x2 = avx._mm256_mul_pd(x, x);
            // `powi(x, 4)` is `x^2 x^2`, `powi(x, 6)` is `x^3 x^3` with `x^3 = x^2 x`.
            let xe = if E2 == 4 {
                avx._mm256_mul_pd(x2, x2)
            } else {
                let x3 = avx._mm256_mul_pd(x2, x);
                avx._mm256_mul_pd(x3, x3)
            };
            let t = avx._mm256_add_pd(r0, avx._mm256_mul_pd(r1, x2));
            pulp::bytemuck::cast(avx._mm256_add_pd(t, avx._mm256_mul_pd(r2, xe)))
        }
    }

    impl<const E2: u32, const D1: usize, const D2: usize> pulp::NullaryFnOnce for Ratio<'_, E2, D1, D2> {
        type Output = ();
        #[inline(always)]
        fn call(self) {
            let Ratio {
                simd,
                factors,
                codes,
                x,
                out,
            } = self;
            let lanes = Lanes::new(simd, factors);
            // Eight agents per iteration (two blocks of four: half the loop's own
            // instructions), then a last block of four and the agents past it one at a time.
            let (c8, codes) = pulp::as_arrays::<8, u32>(codes);
            let (x8, x) = pulp::as_arrays::<8, f64>(x);
            let (o8, out) = pulp::as_arrays_mut::<8, f64>(out);
            for ((c, x), o) in c8.iter().zip(x8).zip(o8.iter_mut()) {
                let (c, x) = (pulp::as_arrays::<4, u32>(c).0, pulp::as_arrays::<4, f64>(x).0);
                let lo = lanes.four::<E2, D1, D2>(&c[0], &x[0]);
                let hi = lanes.four::<E2, D1, D2>(&c[1], &x[1]);
                // An array store, not `copy_from_slice`: that is a call into core's
                // out-of-line copy where the crate is built without LTO.
                *o = [lo[0], lo[1], lo[2], lo[3], hi[0], hi[1], hi[2], hi[3]];
            }
            let (blocks, tail) = pulp::as_arrays::<4, u32>(codes);
            let (xs, x_tail) = pulp::as_arrays::<4, f64>(x);
            let (outs, out_tail) = pulp::as_arrays_mut::<4, f64>(out);
            for ((c, x), o) in blocks.iter().zip(xs).zip(outs.iter_mut()) {
                *o = lanes.four::<E2, D1, D2>(c, x);
            }
            factored::<E2>(factors, tail, x_tail, out_tail);
        }
    }
}

/// [`fused_ratio`] from the agents' rows decoded into three columns, `cols[s][i]` being
/// agent `i`'s `rows[s][f]`: the same operations in the same order, so the same bits, in a
/// loop over contiguous columns that vectorises. Inlined into each instruction-set copy of
/// the chunk (`chunk.rs`).
#[inline(always)]
pub(crate) fn fused_ratio_dense(exps: [u32; 3], cols: [&[f64]; 3], x: &[f64], out: &mut [f64]) {
    match exps {
        [0, 2, 4] => fused3_dense::<0, 2, 4>(cols, x, out),
        [0, 2, 6] => fused3_dense::<0, 2, 6>(cols, x, out),
        _ => unreachable!("no fused kernel for the exponents {exps:?}"),
    }
}

#[inline(always)]
fn fused3_dense<const E0: u32, const E1: u32, const E2: u32>(cols: [&[f64]; 3], x: &[f64], out: &mut [f64]) {
    let n = out.len();
    let (a, b, c, x) = (&cols[0][..n], &cols[1][..n], &cols[2][..n], &x[..n]);
    for i in 0..n {
        let xi = x[i];
        let t = a[i] * powi(xi, E0);
        let t = t + b[i] * powi(xi, E1);
        out[i] = t + c[i] * powi(xi, E2);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integer_powers_match_powi() {
        for k in 0..12u32 {
            for &x in &[0.0, 0.3, 1.0, 1.7, 12.5] {
                let want = if k == 0 { 1.0 } else { f64::powi(x, k as i32) };
                let got = Exponent::Int(k).pow(x);
                assert!(
                    (got - want).abs() <= 1e-15 * want.abs().max(1.0),
                    "{x}^{k}: {got} vs {want}"
                );
            }
        }
    }

    #[test]
    fn classification() {
        assert_eq!(Exponent::of(3.0), Exponent::Int(3));
        assert_eq!(Exponent::of(0.0), Exponent::Int(0));
        assert_eq!(Exponent::of(1.5), Exponent::Real(1.5));
        assert_eq!(Exponent::of(-1.0), Exponent::Real(-1.0));
    }

    #[test]
    fn scaled_powers_accumulate() {
        let coef = [1.0, 2.0, 3.0];
        let x = [2.0, 3.0, 0.5];
        let mut out = [1.0, 1.0, 1.0];
        add_scaled_powers(Exponent::Int(3), 2.0, CoefView::Dense(&coef), &x, &mut out);
        assert_eq!(out, [1.0 + 16.0, 1.0 + 108.0, 1.0 + 0.75]);
        let mut out = [0.0; 3];
        add_scaled_powers(Exponent::Real(1.5), 1.0, CoefView::Dense(&coef), &x, &mut out);
        for i in 0..3 {
            assert!((out[i] - coef[i] * x[i].powf(1.5)).abs() < 1e-15);
        }
    }
}
