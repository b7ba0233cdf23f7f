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
/// `table[(codes[i] >> shift) & mask]` (a family's slots share one code per agent and read
/// their own field of it; the tables are a few KB, so they stay in L1).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Coded<'a> {
    pub codes: &'a [u32],
    pub table: &'a [f64; CODE_TABLE],
    pub shift: u32,
    pub mask: u32,
}

impl Coef for Coded<'_> {
    #[inline(always)]
    fn at(self, i: usize) -> f64 {
        // The last mask makes the index provably in the table (no bounds check).
        self.table[((self.codes[i] >> self.shift) & self.mask) as usize & (CODE_TABLE - 1)]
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

/// `out[i] = rows[0][f] x^e0 + rows[1][f] x^e1 + rows[2][f] x^e2`, `f` agent `i`'s field
/// `(codes[i] >> shift) & mask`, summed left to right: the loops of [`set_scaled_powers`]
/// and [`add_scaled_powers`] over three slots in one pass, with the same roundings when
/// `rows[s][f]` is `power_s * coef_s`. Exponents without a kernel ([`has_fused_ratio`]) are
/// a bug and panic. Inlined into each instruction-set copy of the chunk (`chunk.rs`).
#[inline(always)]
pub(crate) fn fused_ratio(
    exps: [u32; 3],
    codes: &[u32],
    rows: &[[f64; CODE_TABLE]; 3],
    shift: u32,
    mask: u32,
    x: &[f64],
    out: &mut [f64],
) {
    match exps {
        [0, 2, 4] => fused3::<0, 2, 4>(codes, rows, shift, mask, x, out),
        [0, 2, 6] => fused3::<0, 2, 6>(codes, rows, shift, mask, x, out),
        _ => unreachable!("no fused kernel for the exponents {exps:?}"),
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

#[inline(always)]
fn fused3<const E0: u32, const E1: u32, const E2: u32>(
    codes: &[u32],
    rows: &[[f64; CODE_TABLE]; 3],
    shift: u32,
    mask: u32,
    x: &[f64],
    out: &mut [f64],
) {
    let n = out.len();
    let (codes, x) = (&codes[..n], &x[..n]);
    let [a, b, c] = rows;
    for i in 0..n {
        let r = ((codes[i] >> shift) & mask) as usize & (CODE_TABLE - 1);
        let xi = x[i];
        let t = a[r] * powi(xi, E0);
        let t = t + b[r] * powi(xi, E1);
        out[i] = t + c[r] * powi(xi, E2);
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
