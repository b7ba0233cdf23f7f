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

/// `out[i] += scale * coef[i] * x[i]^e`, with one loop per exponent class.
#[inline]
pub(crate) fn add_scaled_powers(e: Exponent, scale: f64, coef: &[f64], x: &[f64], out: &mut [f64]) {
    scaled_powers::<true>(e, scale, coef, x, out);
}

/// `out[i] = scale * coef[i] * x[i]^e`: the first term of a sum, written without first
/// zeroing `out` (one pass less; `0 + t` is `t` but for the sign of a zero term, which no
/// use of a ratio can tell apart).
#[inline]
pub(crate) fn set_scaled_powers(e: Exponent, scale: f64, coef: &[f64], x: &[f64], out: &mut [f64]) {
    scaled_powers::<false>(e, scale, coef, x, out);
}

#[inline(always)]
fn scaled_powers<const ADD: bool>(e: Exponent, scale: f64, coef: &[f64], x: &[f64], out: &mut [f64]) {
    let n = out.len();
    let (coef, x) = (&coef[..n], &x[..n]);
    macro_rules! lp {
        ($f:expr) => {
            for i in 0..n {
                let t = scale * coef[i] * $f(x[i]);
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
        add_scaled_powers(Exponent::Int(3), 2.0, &coef, &x, &mut out);
        assert_eq!(out, [1.0 + 16.0, 1.0 + 108.0, 1.0 + 0.75]);
        let mut out = [0.0; 3];
        add_scaled_powers(Exponent::Real(1.5), 1.0, &coef, &x, &mut out);
        for i in 0..3 {
            assert!((out[i] - coef[i] * x[i].powf(1.5)).abs() < 1e-15);
        }
    }
}
