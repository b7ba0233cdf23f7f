//! How a [`SeparablePolynomial`](super::SeparablePolynomial) stores its coefficients: power
//! slots per resource, each dense or read from a compact code per agent, and the fused
//! ratio tables of a family whose ratio is a polynomial.

use crate::cost::powers::{CODE_TABLE, CoefView, Exponent, Factor, Fields, code_index};
use crate::error::{AimdError, Result};
use std::ops::Range;
use std::sync::Arc;

/// Upper bound on distinct powers per resource (dense slots cost `n` coefficients each).
pub const MAX_POWERS_PER_RESOURCE: usize = 32;

/// One term `coef * x^power` of agent `agent`'s cost in resource `resource`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Term {
    /// Agent index, from 0.
    pub agent: usize,
    /// Resource index, from 0.
    pub resource: usize,
    /// Coefficient `c >= 0`.
    pub coef: f64,
    /// Power `p >= 1` (real).
    pub power: f64,
}

/// Where a slot's per-agent coefficients are.
#[derive(Debug, Clone)]
pub(super) enum Coefs {
    /// One per agent held.
    Dense(Vec<f64>),
    /// Agent `i`'s coefficient is `table[field.index(codes[i])]`, `codes` the family's.
    Coded(CodeField),
}

/// One slot's field of a compact family's per-agent codes and the coefficients it stands
/// for (see [`SeparablePolynomial::from_codes`]).
#[derive(Debug, Clone)]
pub(crate) struct CodeField {
    pub shift: u32,
    pub mask: u32,
    /// Bits of the code itself or-ed into the index: `(code >> shift) & mask | code & low`.
    pub low: u32,
    pub table: Arc<[f64; CODE_TABLE]>,
}

impl CodeField {
    /// The table index of an agent's code.
    #[inline(always)]
    pub(super) fn index(&self, code: u32) -> usize {
        code_index(code, self.shift, self.mask, self.low)
    }

    /// The slot's `power * coefficient` as a [`Factor`], if the field is a small integer
    /// `v` above the two `low` bits of a type `t` (`low == 3`) and `power * table[v << k | t]`
    /// is `mult[t] * v` for every `v` and `t` the field can hold, bit for bit (`mult[t]`
    /// from `v = 1`), so that the product computes what the table holds for every code.
    pub(super) fn factor(&self, power: f64) -> Option<Factor> {
        if self.low != 3 || self.mask & 3 != 0 || self.mask == 0 {
            return None;
        }
        let k = self.mask.trailing_zeros();
        let (pos, mask) = (self.shift + k, self.mask >> k);
        // A field at or above bit 31 would break the permute's index (`wide::Ratio`).
        if pos + (32 - mask.leading_zeros()) > 31 {
            return None;
        }
        let entry = |v: u32, t: u32| power * self.table[self.index(v << pos | t)];
        let mult = [0, 1, 2, 3].map(|t| entry(1, t));
        let scale = f64::from_bits(((1023 - pos) as u64) << 52);
        let scaled = mult.map(|m| m * scale);
        let exact = mult
            .iter()
            .zip(&scaled)
            .all(|(&m, &s)| m.is_finite() && (s == 0.0 || s.is_normal()) && s / scale == m);
        let every =
            (0..=mask).all(|v| (0..4).all(|t| entry(v, t).to_bits() == (mult[t as usize] * f64::from(v)).to_bits()));
        (exact && every).then_some(Factor {
            pos,
            mask,
            mult,
            scaled,
        })
    }
}

#[derive(Debug, Clone)]
pub(super) struct Slot {
    pub(super) power: f64,
    pub(super) cost_exp: Exponent,
    pub(super) grad_exp: Exponent,
    pub(super) hess_exp: Exponent,
    /// Exponent of `f'(x) / x`: `power - 2`.
    pub(super) ratio_exp: Exponent,
    /// The coefficients of the agents held.
    pub(super) coef: Coefs,
}

impl Slot {
    pub(super) fn new(power: f64, coef: Coefs) -> Self {
        Self {
            power,
            cost_exp: Exponent::of(power),
            grad_exp: Exponent::of(power - 1.0),
            hess_exp: Exponent::of(power - 2.0),
            ratio_exp: Exponent::of(power - 2.0),
            coef,
        }
    }
}

/// Bytes of per-agent coefficient data behind `slots`: 8 per dense slot, plus the agent's
/// 4-byte code once if any slot is coded.
pub(super) fn coefficient_bytes<'a>(slots: impl Iterator<Item = &'a Slot>) -> usize {
    let (mut dense, mut coded) = (0, false);
    for s in slots {
        match s.coef {
            Coefs::Dense(_) => dense += 1,
            Coefs::Coded(_) => coded = true,
        }
    }
    dense * std::mem::size_of::<f64>() + if coded { std::mem::size_of::<u32>() } else { 0 }
}

#[derive(Debug, Clone)]
pub(super) struct ResourcePolys {
    pub(super) slots: Vec<Slot>,
    /// `f'(x) / x` in one pass, when the resource has three coded slots of one field.
    pub(super) fused: Option<FusedRatio>,
}

impl ResourcePolys {
    /// Bytes per agent of the decoded columns of a fused resource (0 without them).
    pub(super) fn decoded_bytes_per_agent(&self) -> usize {
        self.fused.as_ref().map_or(0, FusedRatio::dense_bytes_per_agent)
    }
}

/// `f'(x) / x` of a resource whose three slots are coded (the tourist costs), in one pass
/// per chunk that reads each agent's code once, where a loop per slot reads it three times
/// and looks each coefficient up. Each slot's `power_s * table_s[index]`, the product the
/// loop per slot forms first, is a [`Factor`] of the code (a multiplier picked by the type
/// times a small integer field), checked for every index when built, and the sum runs in
/// slot order: the same operations on the same values, so the same bits.
#[derive(Debug, Clone)]
pub(super) struct FusedRatio {
    /// The ratio exponents `power_s - 2` of the three slots.
    pub(super) exps: [u32; 3],
    pub(super) factors: [Factor; 3],
    pub(super) fields: Fields,
    /// Set when the CPU has AVX2 and FMA: the pass forms the products in registers.
    #[cfg(target_arch = "x86_64")]
    pub(super) v3: Option<pulp::x86::V3>,
    /// For at most [`DENSE_FUSED_MAX_AGENTS`] agents held: each agent's products decoded
    /// once, slot by slot (`dense[s * len + i]` is `factors[s].at(code of agent i)`), so the
    /// pass over a chunk reads three contiguous columns and vectorises (the same values, so
    /// the same bits). Above the threshold the columns would not stay in cache and would
    /// cost 24 bytes per agent.
    pub(super) dense: Option<Vec<f64>>,
}

/// Most agents held for which a fused resource also keeps its decoded columns (24 bytes per
/// agent and resource). Chosen with `examples/bench_table` (D-AIMD, 2 threads, before/after
/// binaries alternated): on the sizes {2000, 5000, 20000, 50000} the decoded columns were
/// faster up to 20000 agents and even at 50000, so the threshold lies between; checked on
/// {1000, 10000, 30000, 100000} (the commit that set it gives the numbers).
pub(crate) const DENSE_FUSED_MAX_AGENTS: usize = 32_768;

impl FusedRatio {
    /// The fused form of `slots`, if they are three coded slots whose products factor
    /// ([`CodeField::factor`]) and whose ratio exponents have a kernel
    /// ([`fused_ratio`](crate::cost::powers::fused_ratio)).
    pub(super) fn of(slots: &[Slot]) -> Option<Self> {
        let [a, b, c] = slots else { return None };
        fn factor(s: &Slot) -> Option<(Factor, u32)> {
            match (&s.coef, s.ratio_exp) {
                (Coefs::Coded(f), Exponent::Int(e)) => Some((f.factor(s.power)?, e)),
                _ => None,
            }
        }
        let ((fa, ea), (fb, eb), (fc, ec)) = (factor(a)?, factor(b)?, factor(c)?);
        if !crate::cost::powers::has_fused_ratio([ea, eb, ec]) {
            return None;
        }
        let factors = [fa, fb, fc];
        Some(Self {
            exps: [ea, eb, ec],
            factors,
            fields: Fields::of(&factors),
            #[cfg(target_arch = "x86_64")]
            v3: pulp::x86::V3::try_new(),
            dense: None,
        })
    }

    /// The same, with the decoded columns of the agents whose `codes` these are when they
    /// are few enough ([`DENSE_FUSED_MAX_AGENTS`]), else without.
    pub(super) fn held_by(mut self, codes: &[u32]) -> Self {
        self.dense = (codes.len() <= DENSE_FUSED_MAX_AGENTS).then(|| {
            let len = codes.len();
            let mut d = vec![0.0; 3 * len];
            for (i, &c) in codes.iter().enumerate() {
                for (s, f) in self.factors.iter().enumerate() {
                    d[s * len + i] = f.at(c);
                }
            }
            d
        });
        self
    }

    /// Bytes per agent of the decoded columns (0 without them).
    pub(super) fn dense_bytes_per_agent(&self) -> usize {
        if self.dense.is_some() {
            3 * std::mem::size_of::<f64>()
        } else {
            0
        }
    }
}

/// The per-agent coefficients of one slot ([`SeparablePolynomial::coefficients`](crate::SeparablePolynomial::coefficients)): stored
/// one per agent, or looked up from each agent's compact code; read them by index or in order.
#[derive(Debug, Clone, Copy)]
pub struct Coefficients<'a>(pub(super) CoefView<'a>);

impl<'a> Coefficients<'a> {
    /// Number of agents.
    pub fn len(&self) -> usize {
        self.0.len()
    }

    /// Whether there are no agents (a span of none).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The coefficient of the `i`-th agent of these (panics when `i >= len()`).
    #[inline]
    pub fn get(&self, i: usize) -> f64 {
        assert!(i < self.len(), "coefficient {i} of {}", self.len());
        self.0.at(i)
    }

    /// The coefficients in agent order.
    pub fn iter(&self) -> impl ExactSizeIterator<Item = f64> + 'a {
        let v = self.0;
        (0..v.len()).map(move |i| v.at(i))
    }

    /// The coefficients as a vector (`8 * len()` bytes).
    pub fn to_vec(&self) -> Vec<f64> {
        self.iter().collect()
    }

    /// [`get`](Self::get) without its own check (the storage's index check stays).
    #[inline]
    pub(crate) fn at(&self, i: usize) -> f64 {
        self.0.at(i)
    }
}

/// That `agents` is a range of the `n` agents, the span a cost family may hold
/// (`context` names the input in the error).
pub(crate) fn check_span(context: &str, n: usize, agents: &Range<usize>) -> Result<()> {
    if agents.start > agents.end || agents.end > n {
        return Err(AimdError::input(
            context,
            format!(
                "the span {}..{} is not a range of the {n} agents",
                agents.start, agents.end
            ),
        ));
    }
    Ok(())
}
