//! [`ExactSum`]: a sum of `f64` values held exactly as fixed-point integer limbs and rounded
//! once when read, so that any grouping of the same values gives the same bits.

/// Bits per limb digit; the rest of the `i64` is headroom for carries.
const DIGIT: u32 = 32;
/// Limbs of value: bit 0 is `2^-1074` (the smallest subnormal), the top limb has room for
/// sums far past `f64::MAX`.
const VALUE_LIMBS: usize = 67;
/// Counters of non-finite inputs: `+inf`, `-inf`, NaN.
const SPECIAL: usize = 3;
/// Length of an [`ExactSum`]'s integer form ([`ExactSum::limbs`]).
pub const LIMBS: usize = VALUE_LIMBS + SPECIAL;
/// Adds after which the limbs are normalised, long before an `i64` could overflow.
const RENORMALISE_AFTER: u32 = 1 << 29;

/// An exact sum of `f64` values as a fixed-point integer, rounded once when read.
///
/// The value is `sum_k limbs[k] * 2^(32 k - 1074)`; each add touches at most three limbs.
/// Two sums combine by adding their limbs ([`ExactSum::merge`], or an element-wise
/// integer sum of [`ExactSum::limbs`] across processes), so the order and grouping of the
/// inputs never changes the result. Non-finite inputs are counted and give `inf`/NaN as a
/// float sum would (`inf + -inf` is NaN); a finite sum beyond `f64::MAX` rounds to `inf`.
///
/// ```
/// # use aimd_core::ExactSum;
/// let mut s = ExactSum::new();
/// for x in [1e100, 1.0, -1e100, 1e-300] {
///     s.add(x);
/// }
/// assert_eq!(s.value(), 1.0 + 1e-300); // a float sum in this order gives 1e-300
/// ```
#[derive(Clone)]
pub struct ExactSum {
    limbs: [i64; LIMBS],
    /// Limbs `lo..hi` may be non-zero (the value limbs only); kept so small sums stay cheap.
    lo: usize,
    hi: usize,
    adds: u32,
    /// Finite non-zero values added since the last clear (saturating; a merge counts as
    /// many), and the first of them: a sum of one value is that value, read back without
    /// rounding the limbs (the common case of a population in one chunk).
    count: u32,
    only: f64,
}

impl std::fmt::Debug for ExactSum {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ExactSum")
            .field("value", &self.value())
            .finish_non_exhaustive()
    }
}

impl Default for ExactSum {
    fn default() -> Self {
        Self::new()
    }
}

impl ExactSum {
    /// The empty sum (0).
    pub const fn new() -> Self {
        Self {
            limbs: [0; LIMBS],
            lo: VALUE_LIMBS,
            hi: 0,
            adds: 0,
            count: 0,
            only: 0.0,
        }
    }

    /// Back to 0, clearing only what was touched.
    #[inline]
    pub fn clear(&mut self) {
        if self.lo < self.hi {
            self.limbs[self.lo..self.hi].fill(0);
        }
        self.limbs[VALUE_LIMBS..].fill(0);
        self.lo = VALUE_LIMBS;
        self.hi = 0;
        self.adds = 0;
        self.count = 0;
    }

    /// Adds `x` exactly.
    #[inline]
    pub fn add(&mut self, x: f64) {
        if x == 0.0 {
            return;
        }
        if !x.is_finite() {
            let which = if x.is_nan() {
                2
            } else if x > 0.0 {
                0
            } else {
                1
            };
            self.limbs[VALUE_LIMBS + which] += 1;
            return;
        }
        let bits = x.to_bits();
        let exp = ((bits >> 52) & 0x7ff) as usize;
        let frac = bits & ((1 << 52) - 1);
        // x = mant * 2^(p - 1074)
        let (mant, p) = if exp == 0 {
            (frac, 0)
        } else {
            (frac | (1 << 52), exp - 1)
        };
        let (k, s) = (p / DIGIT as usize, p % DIGIT as usize);
        let wide = u128::from(mant) << s;
        let d = [
            (wide & 0xffff_ffff) as i64,
            ((wide >> 32) & 0xffff_ffff) as i64,
            (wide >> 64) as i64,
        ];
        let limbs = &mut self.limbs[k..k + 3];
        if x > 0.0 {
            for (l, d) in limbs.iter_mut().zip(d) {
                *l += d;
            }
        } else {
            for (l, d) in limbs.iter_mut().zip(d) {
                *l -= d;
            }
        }
        self.lo = self.lo.min(k);
        self.hi = self.hi.max(k + 3);
        self.adds += 1;
        if self.count == 0 {
            self.only = x;
        }
        self.count = self.count.saturating_add(1);
        if self.adds >= RENORMALISE_AFTER {
            self.normalise();
        }
    }

    /// Adds every value of `v`.
    pub fn add_all(&mut self, v: &[f64]) {
        for &x in v {
            self.add(x);
        }
    }

    /// Adds another sum to this one (exact, associative, commutative).
    pub fn merge(&mut self, other: &Self) {
        for (a, b) in self.limbs.iter_mut().zip(&other.limbs) {
            *a += b;
        }
        self.lo = self.lo.min(other.lo);
        self.hi = self.hi.max(other.hi);
        self.adds = self.adds.saturating_add(other.adds);
        self.count = u32::MAX;
        self.normalise();
    }

    /// Propagates carries so every value limb but the top one is a digit in `[0, 2^32)`.
    /// Afterwards the limbs of any number of sums (below 2^30 of them) can be added as
    /// plain integers without overflow.
    pub fn normalise(&mut self) {
        let hi = self.hi.min(VALUE_LIMBS);
        if self.lo >= hi {
            return;
        }
        let top = VALUE_LIMBS - 1;
        let (mut carry, mut k) = (0, self.lo);
        while k < top && (k < hi || carry != 0) {
            let v = self.limbs[k] + carry;
            carry = v >> DIGIT;
            self.limbs[k] = v - (carry << DIGIT);
            k += 1;
        }
        if k == top {
            self.limbs[top] += carry;
            self.hi = VALUE_LIMBS;
        } else {
            self.hi = hi.max(k);
        }
        self.adds = 0;
    }

    /// The integer form (normalised first): add these element-wise across sums, in any
    /// order, and read the total back with [`ExactSum::from_limbs`].
    pub fn limbs(&mut self) -> &[i64; LIMBS] {
        self.normalise();
        &self.limbs
    }

    /// A sum from its integer form (the element-wise total of [`ExactSum::limbs`] of fewer
    /// than 2^30 normalised sums).
    pub fn from_limbs(limbs: &[i64; LIMBS]) -> Self {
        let mut s = Self::new();
        s.limbs.copy_from_slice(limbs);
        s.lo = 0;
        s.hi = VALUE_LIMBS;
        s.count = u32::MAX;
        s.normalise();
        s
    }

    /// The sum, correctly rounded to the nearest `f64` (ties to even).
    pub fn value(&self) -> f64 {
        let [pos, neg, nan] = [0, 1, 2].map(|i| self.limbs[VALUE_LIMBS + i]);
        if nan > 0 || (pos > 0 && neg > 0) {
            return f64::NAN;
        }
        if pos > 0 {
            return f64::INFINITY;
        }
        if neg > 0 {
            return f64::NEG_INFINITY;
        }
        if self.count == 1 {
            return self.only;
        }
        if self.lo >= self.hi.min(VALUE_LIMBS) {
            return 0.0;
        }
        let mut d = self.clone();
        d.normalise();
        let negative = d.limbs[VALUE_LIMBS - 1] < 0;
        if negative {
            for l in &mut d.limbs[..VALUE_LIMBS] {
                *l = -*l;
            }
            d.lo = 0;
            d.hi = VALUE_LIMBS;
            d.normalise();
        }
        let mag = round_digits(&d.limbs[..VALUE_LIMBS]);
        if negative { -mag } else { mag }
    }
}

/// What [`ExactSum`] gives for the one value `v`: `v` itself, but `+0.0` for either zero
/// (a zero is not added).
#[inline]
pub(crate) fn exact_sum_of_one(v: f64) -> f64 {
    if v == 0.0 { 0.0 } else { v }
}

/// Bits `r..r+width` (width <= 64) of the non-negative digit string `digits`, and whether
/// any bit below `r` is set.
fn bits_at(digits: &[i64], r: usize, width: usize) -> (u64, bool) {
    let k0 = r / DIGIT as usize;
    let mut w: u128 = 0;
    for i in (0..3).rev() {
        let digit = digits.get(k0 + i).copied().unwrap_or(0) as u128;
        w = (w << DIGIT) | digit;
    }
    let w = (w >> (r % DIGIT as usize)) & ((1u128 << width) - 1);
    let low_bits = digits[k0] as u64 & ((1u64 << (r % DIGIT as usize)) - 1);
    let sticky = low_bits != 0 || digits[..k0].iter().any(|&d| d != 0);
    (w as u64, sticky)
}

/// The nearest `f64` to a non-negative digit string (digits in `[0, 2^32)`).
fn round_digits(digits: &[i64]) -> f64 {
    let Some(top) = digits.iter().rposition(|&d| d != 0) else {
        return 0.0;
    };
    // Position of the leading one, bit 0 being 2^-1074.
    let lead = top * DIGIT as usize + 63 - (digits[top] as u64).leading_zeros() as usize;
    if lead <= 52 {
        // Below 2^-1021: the value is an exact multiple of 2^-1074 with at most 53 bits,
        // and its bits are the subnormal (or smallest normal) encoding itself.
        let (w, _) = bits_at(digits, 0, 53);
        return f64::from_bits(w);
    }
    // Keep 53 bits from `lead` down, with one guard bit below them.
    let r = lead - 53;
    let (w, sticky) = bits_at(digits, r, 54);
    let (mut mant, guard) = (w >> 1, w & 1 == 1);
    let mut lsb = r + 1; // position of mant's lowest bit
    if guard && (sticky || mant & 1 == 1) {
        mant += 1;
        if mant == 1 << 53 {
            mant >>= 1;
            lsb += 1;
        }
    }
    // A normal double mant * 2^(lsb - 1074) has biased exponent lsb + 1.
    let exp = lsb as u64 + 1;
    if exp >= 0x7ff {
        return f64::INFINITY;
    }
    f64::from_bits((exp << 52) | (mant & ((1 << 52) - 1)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sum_of_one_value_is_the_exact_sum() {
        let tiny = f64::from_bits(1); // the smallest subnormal
        for v in [
            0.0,
            -0.0,
            1.0,
            -2.5,
            1e300,
            -1e-300,
            tiny,
            f64::MAX,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ] {
            let want = exact(&[v]);
            assert_eq!(exact_sum_of_one(v).to_bits(), want.to_bits(), "{v:e}");
        }
        assert!(exact_sum_of_one(f64::NAN).is_nan() && exact(&[f64::NAN]).is_nan());
    }

    fn exact(v: &[f64]) -> f64 {
        let mut s = ExactSum::new();
        s.add_all(v);
        s.value()
    }

    #[test]
    fn exact_cases() {
        assert_eq!(exact(&[]), 0.0);
        assert_eq!(exact(&[0.1, 0.2]), 0.1 + 0.2); // one rounding, as IEEE addition
        assert_eq!(exact(&[1e100, 1.0, -1e100]), 1.0);
        assert_eq!(exact(&[f64::MAX, f64::MAX, -f64::MAX]), f64::MAX);
        assert_eq!(exact(&[f64::MAX, f64::MAX]), f64::INFINITY);
        assert_eq!(exact(&[-f64::MAX, -f64::MAX]), f64::NEG_INFINITY);
        let tiny = f64::from_bits(1);
        assert_eq!(exact(&[tiny, tiny, tiny]), f64::from_bits(3));
        assert_eq!(
            exact(&[f64::MIN_POSITIVE, -tiny]),
            f64::from_bits(f64::MIN_POSITIVE.to_bits() - 1)
        );
        assert_eq!(exact(&[-3.5, 1.25]), -2.25);
        // Ties to even: 2^53 + 1 is halfway between 2^53 and 2^53 + 2.
        let big = 9_007_199_254_740_992.0;
        assert_eq!(exact(&[big, 1.0]), big);
        assert_eq!(exact(&[big, 1.0, 1e-300]), big + 2.0); // sticky bit breaks the tie
        assert_eq!(exact(&[big + 2.0, 1.0]), big + 4.0);
        assert!(exact(&[f64::INFINITY, f64::NEG_INFINITY]).is_nan());
        assert!(exact(&[1.0, f64::NAN]).is_nan());
        assert_eq!(exact(&[f64::INFINITY, 1.0]), f64::INFINITY);
        assert_eq!(exact(&[1.0, -1.0]).to_bits(), 0.0f64.to_bits());
    }

    /// A sum of one value is read back without rounding the limbs: it must be the value
    /// the limbs round to, for every kind of double, also after clears and merges.
    #[test]
    fn one_value_reads_back_as_the_limbs_round() {
        let tiny = f64::from_bits(1);
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut values = vec![
            1.0,
            -1.0,
            tiny,
            -tiny,
            f64::MIN_POSITIVE,
            f64::MAX,
            -f64::MAX,
            0.1,
            3e-310,
        ];
        for _ in 0..2000 {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let v = f64::from_bits(state);
            if v.is_finite() {
                values.push(v);
            }
        }
        for &v in &values {
            let mut s = ExactSum::new();
            s.add(v);
            let mut rounded = s.clone();
            rounded.count = u32::MAX; // force the limb path
            assert_eq!(s.value().to_bits(), rounded.value().to_bits(), "{v:e}");
            assert_eq!(s.value().to_bits(), v.to_bits(), "{v:e}");
            s.clear();
            s.add(0.0);
            s.add(v);
            assert_eq!(s.value().to_bits(), v.to_bits(), "{v:e} after a clear and a zero");
            let mut t = ExactSum::new();
            t.merge(&s);
            assert_eq!(t.value().to_bits(), v.to_bits(), "{v:e} merged into an empty sum");
        }
        let mut two = ExactSum::new();
        two.add(1.0);
        two.add(-1.0);
        assert_eq!(two.value().to_bits(), 0.0f64.to_bits());
    }

    /// The exact sum of two doubles is their IEEE sum (one correct rounding), whatever
    /// their exponents; and a third value that cancels one of them returns the other.
    #[test]
    fn pairs_round_like_ieee_addition() {
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        for _ in 0..40_000 {
            let a = f64::from_bits(next());
            let b = if next() % 4 == 0 {
                f64::from_bits(next())
            } else {
                // Nearby exponents, where rounding is most often in play.
                let e = ((a.to_bits() >> 52) & 0x7ff) as i64 + (next() % 120) as i64 - 60;
                f64::from_bits((next() & 0x800f_ffff_ffff_ffff) | ((e.clamp(0, 2046) as u64) << 52))
            };
            if !(a.is_finite() && b.is_finite()) {
                continue;
            }
            let want = a + b;
            let got = exact(&[a, b]);
            assert!(
                got == want || (got.is_nan() && want.is_nan()),
                "{a:e} + {b:e}: {got:e} vs {want:e}"
            );
            if (a + b).is_finite() {
                assert_eq!(exact(&[a, b, -a]).to_bits(), (b + 0.0).to_bits(), "{a:e} {b:e}");
            }
        }
    }

    /// Many terms on a common grid of 2^-40: the exact sum is an integer, and Rust's
    /// i128-to-f64 conversion rounds it to nearest-even, as the sum must be.
    #[test]
    fn many_terms_round_once() {
        let mut state = 0x2545_f491_4f6c_dd1du64;
        for round in 0..300 {
            let terms = 2 + round % 50;
            let mut exact: i128 = 0;
            let mut s = ExactSum::new();
            for _ in 0..terms {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                let k = (state >> (11 + round % 40)) as i128 * if state & 1 == 0 { 1 } else { -1 };
                exact += k;
                s.add(k as f64 * (-40f64).exp2());
            }
            let want = exact as f64 * (-40f64).exp2();
            assert_eq!(s.value().to_bits(), (want + 0.0).to_bits(), "round {round}");
        }
    }

    #[test]
    fn grouping_does_not_matter() {
        let v: Vec<f64> = (0..5000)
            .map(|i| {
                ((i * 7919) % 1013) as f64 * 1.1e-3 * if i % 3 == 0 { -1.0 } else { 1.0 } * 10f64.powi(i % 40 - 20)
            })
            .collect();
        let whole = exact(&v);
        for parts in [1, 2, 3, 7, 64] {
            let mut total = [0i64; LIMBS];
            for chunk in v.chunks(v.len().div_ceil(parts)) {
                let mut s = ExactSum::new();
                s.add_all(chunk);
                for (t, l) in total.iter_mut().zip(s.limbs()) {
                    *t += l;
                }
            }
            assert_eq!(
                ExactSum::from_limbs(&total).value().to_bits(),
                whole.to_bits(),
                "{parts} parts"
            );
        }
        let mut rev = v.clone();
        rev.reverse();
        assert_eq!(exact(&rev).to_bits(), whole.to_bits());
    }
}
