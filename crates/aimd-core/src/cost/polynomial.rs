//! Separable polynomial costs `f_i(x) = sum_j sum_t c_ijt x_ij^p_t` with `c >= 0`, real
//! `p >= 1`, stored per resource as a few "power slots" shared by all agents.
//!
//! Layout: for resource `j` the distinct powers that appear anywhere in that resource are
//! the slots; slot `s` stores one coefficient per agent, contiguous (`coef[s*n + i]`, zero
//! where the agent has no such term). The gradient of a block is then one vectorisable
//! loop per slot, with the exponent fixed for the whole loop.
//!
//! A family may instead hold one compact code per agent (the tourist population,
//! [`Tourist::costs`](crate::Tourist::costs)): every slot then looks its agent's coefficient
//! up in a small table by a field of that code, the very `f64` it would have stored, so the
//! two storages compute bit for bit the same (4 bytes per agent instead of 8 per slot).

use super::powers::{
    CODE_TABLE, Coded, CoefView, Exponent, Factor, Fields, add_scaled_powers, code_index, set_scaled_powers,
};
use super::{Cost, Gradient, SeparableCost};
use crate::columns::{Columns, ColumnsMut};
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
enum Coefs {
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
    fn index(&self, code: u32) -> usize {
        code_index(code, self.shift, self.mask, self.low)
    }

    /// The slot's `power * coefficient` as a [`Factor`], if the field is a small integer
    /// `v` above the two `low` bits of a type `t` (`low == 3`) and `power * table[v << k | t]`
    /// is `mult[t] * v` for every `v` and `t` the field can hold, bit for bit (`mult[t]`
    /// from `v = 1`), so that the product computes what the table holds for every code.
    fn factor(&self, power: f64) -> Option<Factor> {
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
struct Slot {
    power: f64,
    cost_exp: Exponent,
    grad_exp: Exponent,
    hess_exp: Exponent,
    /// Exponent of `f'(x) / x`: `power - 2`.
    ratio_exp: Exponent,
    /// The coefficients of the agents held.
    coef: Coefs,
}

impl Slot {
    fn new(power: f64, coef: Coefs) -> Self {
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
fn coefficient_bytes<'a>(slots: impl Iterator<Item = &'a Slot>) -> usize {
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
struct ResourcePolys {
    slots: Vec<Slot>,
    /// `f'(x) / x` in one pass, when the resource has three coded slots of one field.
    fused: Option<FusedRatio>,
}

impl ResourcePolys {
    /// Bytes per agent of the decoded columns of a fused resource (0 without them).
    fn decoded_bytes_per_agent(&self) -> usize {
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
struct FusedRatio {
    /// The ratio exponents `power_s - 2` of the three slots.
    exps: [u32; 3],
    factors: [Factor; 3],
    fields: Fields,
    /// Set when the CPU has AVX2 and FMA: the pass forms the products in registers.
    #[cfg(target_arch = "x86_64")]
    v3: Option<pulp::x86::V3>,
    /// For at most [`DENSE_FUSED_MAX_AGENTS`] agents held: each agent's products decoded
    /// once, slot by slot (`dense[s * len + i]` is `factors[s].at(code of agent i)`), so the
    /// pass over a chunk reads three contiguous columns and vectorises (the same values, so
    /// the same bits). Above the threshold the columns would not stay in cache and would
    /// cost 24 bytes per agent.
    dense: Option<Vec<f64>>,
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
    /// ([`fused_ratio`](super::powers::fused_ratio)).
    fn of(slots: &[Slot]) -> Option<Self> {
        let [a, b, c] = slots else { return None };
        fn factor(s: &Slot) -> Option<(Factor, u32)> {
            match (&s.coef, s.ratio_exp) {
                (Coefs::Coded(f), Exponent::Int(e)) => Some((f.factor(s.power)?, e)),
                _ => None,
            }
        }
        let ((fa, ea), (fb, eb), (fc, ec)) = (factor(a)?, factor(b)?, factor(c)?);
        if !super::powers::has_fused_ratio([ea, eb, ec]) {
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
    fn held_by(mut self, codes: &[u32]) -> Self {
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
    fn dense_bytes_per_agent(&self) -> usize {
        if self.dense.is_some() {
            3 * std::mem::size_of::<f64>()
        } else {
            0
        }
    }
}

/// Separable polynomial costs for `n` agents and `m` resources.
///
/// A family may hold the coefficients of a window of its agents only (`stored()`, see
/// [`window`](Self::window)): one rank of a sharded run keeps its own agents' costs. It is
/// then evaluated for those agents only (indices stay global); asking for any other agent
/// is a bug and panics.
#[derive(Debug, Clone)]
pub struct SeparablePolynomial {
    n: usize,
    m: usize,
    /// The coefficients held are those of the global agents `first..first + len`.
    first: usize,
    len: usize,
    /// One code per agent held when some slot is [`Coefs::Coded`], else empty.
    codes: Vec<u32>,
    per_resource: Vec<ResourcePolys>,
}

impl SeparablePolynomial {
    /// Builds the family from a list of terms. Terms of the same agent, resource and power
    /// are added together.
    ///
    /// Errors: an index outside `n`/`m`, a coefficient that is negative or not finite, a
    /// power below 1 or not finite, an (agent, resource) pair without a strictly convex term
    /// (`c > 0` and `p > 1`, docs/model.md section 6), or more than
    /// [`MAX_POWERS_PER_RESOURCE`] distinct powers in one resource, or more agents (`n`) or
    /// resources (`m`) than fit the [`MemoryLimit`](crate::MemoryLimit) in force.
    ///
    /// ```
    /// # use aimd_core::{SeparablePolynomial, Term};
    /// let t = |agent, resource, coef, power| Term { agent, resource, coef, power };
    /// let f = SeparablePolynomial::from_terms(2, 1, &[t(0, 0, 1.0, 2.0), t(1, 0, 1.0, 1.0)]);
    /// // Agent 1 has only a linear term: its optimum would not be unique.
    /// assert!(f.unwrap_err().to_string().contains("agent 1"));
    /// ```
    pub fn from_terms(n: usize, m: usize, terms: &[Term]) -> Result<Self> {
        const CTX: &str = "separable polynomial costs";
        if n == 0 || m == 0 {
            return Err(AimdError::input(
                CTX,
                format!("need at least one agent and one resource, got n = {n}, m = {m}"),
            ));
        }
        // Per resource: its list of powers and its slots.
        crate::limits::memory::check("m", m, (m as u128).saturating_mul(48))?;
        let mut powers: Vec<Vec<f64>> = vec![Vec::new(); m];
        for (k, t) in terms.iter().enumerate() {
            let name = |f: &str| format!("terms[{k}].{f}");
            if t.agent >= n {
                return Err(AimdError::parameter(
                    name("agent"),
                    t.agent,
                    format!("an agent index in 0..{n}"),
                ));
            }
            if t.resource >= m {
                return Err(AimdError::parameter(
                    name("resource"),
                    t.resource,
                    format!("a resource index in 0..{m}"),
                ));
            }
            if !(t.coef.is_finite() && t.coef >= 0.0) {
                return Err(AimdError::parameter(name("coef"), t.coef, "a finite number >= 0"));
            }
            if !(t.power.is_finite() && t.power >= 1.0) {
                return Err(AimdError::parameter(name("power"), t.power, "a finite number >= 1"));
            }
            let ps = &mut powers[t.resource];
            if !ps.contains(&t.power) {
                ps.push(t.power);
            }
        }
        let slots: usize = powers.iter().map(Vec::len).sum();
        crate::limits::memory::check("n", n, crate::limits::memory::product(&[n as u128, slots as u128, 8]))?;
        let mut per_resource = Vec::with_capacity(m);
        for (j, mut ps) in powers.into_iter().enumerate() {
            if ps.len() > MAX_POWERS_PER_RESOURCE {
                return Err(AimdError::input(
                    CTX,
                    format!(
                        "resource {j} uses {} distinct powers; at most {MAX_POWERS_PER_RESOURCE} are supported",
                        ps.len()
                    ),
                ));
            }
            ps.sort_by(f64::total_cmp);
            let slots = ps
                .into_iter()
                .map(|p| Slot::new(p, Coefs::Dense(vec![0.0; n])))
                .collect();
            per_resource.push(ResourcePolys { slots, fused: None });
        }
        for t in terms {
            let r = &mut per_resource[t.resource];
            let s = r
                .slots
                .iter_mut()
                .find(|s| s.power == t.power)
                .expect("every power has a slot");
            if let Coefs::Dense(c) = &mut s.coef {
                c[t.agent] += t.coef;
            }
        }
        Self::checked(n, m, 0..n, Vec::new(), per_resource)
    }

    /// The family of the global agents `held` of `n`, checked to be strictly convex.
    fn checked(
        n: usize,
        m: usize,
        held: Range<usize>,
        codes: Vec<u32>,
        per_resource: Vec<ResourcePolys>,
    ) -> Result<Self> {
        let f = Self {
            n,
            m,
            first: held.start,
            len: held.len(),
            codes,
            per_resource,
        };
        f.check_strictly_convex()?;
        Ok(f)
    }

    /// Builds the family from dense power slots: `slots[j]` lists the `(power, coefficients)`
    /// of resource `j`, one coefficient per agent (zero where the agent has no such term).
    /// The same family as [`from_terms`](Self::from_terms) with one term per non-zero
    /// coefficient, without a list of terms: a large population needs no more memory than
    /// its coefficients. Slots of equal power are added together.
    ///
    /// Errors: as for `from_terms`, and a coefficient vector whose length is not `n`.
    ///
    /// ```
    /// # use aimd_core::{SeparablePolynomial, Term};
    /// let f = SeparablePolynomial::from_slots(2, vec![vec![(4.0, vec![0.0, 1.0]), (2.0, vec![3.0, 1.0])]])?;
    /// assert_eq!(f.powers(0), vec![2.0, 4.0]);
    /// assert_eq!(f.terms()[0], Term { agent: 0, resource: 0, coef: 3.0, power: 2.0 });
    /// # Ok::<(), aimd_core::AimdError>(())
    /// ```
    pub fn from_slots(n: usize, slots: Vec<Vec<(f64, Vec<f64>)>>) -> Result<Self> {
        Self::from_slots_window(n, 0..n, slots)
    }

    /// [`from_slots`](Self::from_slots) holding the global agents `agents` of `n` only: each
    /// slot has one coefficient per agent of `agents`, and the slots are those of the whole
    /// population (the same powers in every window, so every window computes as the whole
    /// family would). Checks are of the window's agents (errors name global agents).
    ///
    /// ```
    /// # use aimd_core::{SeparableCost, SeparablePolynomial};
    /// // Agents 2 and 3 of 4, one resource: 3 x^2 and x^2.
    /// let f = SeparablePolynomial::from_slots_window(4, 2..4, vec![vec![(2.0, vec![3.0, 1.0])]])?;
    /// assert_eq!((f.n_agents(), f.stored()), (4, 2..4));
    /// assert_eq!(f.piece_derivative(2, 0, 1.0), 6.0);
    /// # Ok::<(), aimd_core::AimdError>(())
    /// ```
    pub fn from_slots_window(n: usize, agents: Range<usize>, slots: Vec<Vec<(f64, Vec<f64>)>>) -> Result<Self> {
        let m = slots.len();
        check_window("separable polynomial costs", n, &agents)?;
        let held = agents.len();
        if n == 0 || m == 0 {
            return Err(AimdError::input(
                "separable polynomial costs",
                format!("need at least one agent and one resource, got n = {n}, m = {m}"),
            ));
        }
        let mut per_resource = Vec::with_capacity(m);
        for (j, list) in slots.into_iter().enumerate() {
            let mut merged: Vec<Slot> = Vec::with_capacity(list.len());
            for (s, (power, coef)) in list.into_iter().enumerate() {
                let name = |f: &str| format!("slots[{j}][{s}].{f}");
                if !(power.is_finite() && power >= 1.0) {
                    return Err(AimdError::parameter(name("power"), power, "a finite number >= 1"));
                }
                if coef.len() != held {
                    return Err(AimdError::parameter(
                        name("coefficients"),
                        format!("{} values", coef.len()),
                        format!("one per agent ({held})"),
                    ));
                }
                if let Some(i) = coef.iter().position(|c| !(c.is_finite() && *c >= 0.0)) {
                    return Err(AimdError::parameter(
                        format!("slots[{j}][{s}].coefficients[{}]", agents.start + i),
                        coef[i],
                        "a finite number >= 0",
                    ));
                }
                match merged.iter_mut().find(|t| t.power == power) {
                    Some(Slot {
                        coef: Coefs::Dense(t), ..
                    }) => t.iter_mut().zip(&coef).for_each(|(a, b)| *a += b),
                    Some(_) => unreachable!("slots built here are dense"),
                    None => merged.push(Slot::new(power, Coefs::Dense(coef))),
                }
            }
            if merged.len() > MAX_POWERS_PER_RESOURCE {
                return Err(AimdError::input(
                    "separable polynomial costs",
                    format!(
                        "resource {j} uses {} distinct powers; at most {MAX_POWERS_PER_RESOURCE} are supported",
                        merged.len()
                    ),
                ));
            }
            merged.sort_by(|a, b| a.power.total_cmp(&b.power));
            per_resource.push(ResourcePolys {
                slots: merged,
                fused: None,
            });
        }
        Self::checked(n, m, agents, Vec::new(), per_resource)
    }

    /// A compact family of the global agents `agents` of `n`: one code per agent held, and
    /// for each resource `j` its slots `(power, field)`, ascending and of distinct powers,
    /// agent `i`'s coefficient of a slot being `field.table[(codes[i] >> field.shift) &
    /// field.mask | codes[i] & field.low]`. The slots are those of the whole population, as for
    /// [`from_slots_window`](Self::from_slots_window).
    ///
    /// Errors: a window that is not a range of the `n` agents, a code per agent missing, a
    /// mask wider than the table, a table entry negative or not finite, a power not above 1
    /// or not finite, powers not ascending, and the checks of `from_terms` (strict convexity
    /// of every agent held).
    pub(crate) fn from_codes(
        n: usize,
        agents: Range<usize>,
        codes: Vec<u32>,
        slots: Vec<Vec<(f64, CodeField)>>,
    ) -> Result<Self> {
        const CTX: &str = "separable polynomial costs";
        check_window(CTX, n, &agents)?;
        let m = slots.len();
        if n == 0 || m == 0 {
            return Err(AimdError::input(
                CTX,
                format!("need at least one agent and one resource, got n = {n}, m = {m}"),
            ));
        }
        if codes.len() != agents.len() {
            return Err(AimdError::parameter(
                "codes",
                format!("{} values", codes.len()),
                format!("one per agent ({})", agents.len()),
            ));
        }
        let mut per_resource = Vec::with_capacity(m);
        for (j, list) in slots.into_iter().enumerate() {
            let mut out: Vec<Slot> = Vec::with_capacity(list.len());
            for (s, (power, field)) in list.into_iter().enumerate() {
                let name = |f: &str| format!("slots[{j}][{s}].{f}");
                if !(power.is_finite() && power >= 1.0) {
                    return Err(AimdError::parameter(name("power"), power, "a finite number >= 1"));
                }
                if out.last().is_some_and(|p| p.power >= power) {
                    return Err(AimdError::parameter(name("power"), power, "above the slot before it"));
                }
                if (field.mask | field.low) as usize >= CODE_TABLE || field.shift >= 32 {
                    return Err(AimdError::parameter(
                        name("mask"),
                        format!("{:#x} << {} | {:#x}", field.mask, field.shift, field.low),
                        format!("a field of a u32 code below {CODE_TABLE}"),
                    ));
                }
                if let Some(k) = field.table.iter().position(|c| !(c.is_finite() && *c >= 0.0)) {
                    return Err(AimdError::parameter(
                        format!("slots[{j}][{s}].table[{k}]"),
                        field.table[k],
                        "a finite number >= 0",
                    ));
                }
                out.push(Slot::new(power, Coefs::Coded(field)));
            }
            per_resource.push(ResourcePolys {
                fused: FusedRatio::of(&out).map(|f| f.held_by(&codes)),
                slots: out,
            });
        }
        Self::checked(n, m, agents, codes, per_resource)
    }

    /// The coefficients of slot `s` of the agents held at `local` (indices into the held).
    #[inline]
    fn view<'a>(&'a self, s: &'a Slot, local: Range<usize>) -> CoefView<'a> {
        match &s.coef {
            Coefs::Dense(c) => CoefView::Dense(&c[local]),
            Coefs::Coded(f) => CoefView::Coded(Coded {
                codes: &self.codes[local],
                table: &f.table,
                shift: f.shift,
                mask: f.mask,
                low: f.low,
            }),
        }
    }

    /// The coefficient of slot `s` of the agent held at `at`.
    #[inline]
    fn coef_at(&self, s: &Slot, at: usize) -> f64 {
        self.view(s, at..at + 1).at(0)
    }

    /// Bytes of per-agent coefficient data held per agent: 8 per dense slot, plus 4 for
    /// the code of a compact family (a tourist population holds 4, not 72), plus, for a
    /// compact family of at most 32,768 agents held, its decoded columns (24 per resource,
    /// kept where they fit in cache because a pass over them vectorises).
    ///
    /// ```
    /// # use aimd_core::Tourist;
    /// assert_eq!(Tourist::generate(40_000, 1)?.costs()?.bytes_per_agent(), 4);
    /// assert_eq!(Tourist::generate(100, 1)?.costs()?.bytes_per_agent(), 4 + 3 * 24);
    /// # Ok::<(), aimd_core::AimdError>(())
    /// ```
    pub fn bytes_per_agent(&self) -> usize {
        let decoded: usize = self
            .per_resource
            .iter()
            .map(ResourcePolys::decoded_bytes_per_agent)
            .sum();
        coefficient_bytes(self.per_resource.iter().flat_map(|r| &r.slots)) + decoded
    }

    /// Whether the family holds one compact code per agent (a tourist population) rather
    /// than one coefficient per agent and slot.
    pub fn is_compact(&self) -> bool {
        self.per_resource
            .iter()
            .flat_map(|r| &r.slots)
            .any(|s| matches!(s.coef, Coefs::Coded(_)))
    }

    /// The same family holding the coefficients of the global agents `agents` only (within
    /// [`stored`](Self::stored)); the slots (powers) stay those of the whole family.
    pub fn window(&self, agents: Range<usize>) -> Result<Self> {
        let held = self.stored();
        if agents.start > agents.end || agents.start < held.start || agents.end > held.end {
            return Err(AimdError::input(
                "separable polynomial costs",
                format!(
                    "the window {}..{} is not within the agents held, {}..{}",
                    agents.start, agents.end, held.start, held.end
                ),
            ));
        }
        let local = self.local(agents.clone());
        let per_resource = self
            .per_resource
            .iter()
            .map(|r| ResourcePolys {
                fused: r.fused.as_ref().map(|f| {
                    let f = FusedRatio {
                        dense: None,
                        ..f.clone()
                    };
                    f.held_by(&self.codes[local.clone()])
                }),
                slots: r
                    .slots
                    .iter()
                    .map(|s| {
                        let coef = match &s.coef {
                            Coefs::Dense(c) => Coefs::Dense(c[local.clone()].to_vec()),
                            Coefs::Coded(f) => Coefs::Coded(f.clone()),
                        };
                        Slot::new(s.power, coef)
                    })
                    .collect(),
            })
            .collect();
        let codes = if self.codes.is_empty() {
            Vec::new()
        } else {
            self.codes[local].to_vec()
        };
        Ok(Self {
            n: self.n,
            m: self.m,
            first: agents.start,
            len: agents.len(),
            codes,
            per_resource,
        })
    }

    /// The global agents whose coefficients this family holds (all `0..n` unless it is a
    /// [`window`](Self::window)).
    pub fn stored(&self) -> Range<usize> {
        self.first..self.first + self.len
    }

    /// Where the global `agents` are in the coefficient vectors.
    #[inline]
    fn local(&self, agents: Range<usize>) -> Range<usize> {
        agents.start - self.first..agents.end - self.first
    }

    /// Where global agent `agent` is in the coefficient vectors.
    #[inline]
    fn at(&self, agent: usize) -> usize {
        agent - self.first
    }

    fn check_strictly_convex(&self) -> Result<()> {
        for j in 0..self.m {
            for i in self.stored() {
                let i_at = self.at(i);
                let slots = &self.per_resource[j].slots;
                let has_terms = slots.iter().any(|s| self.coef_at(s, i_at) > 0.0);
                let strict = slots.iter().any(|s| s.power > 1.0 && self.coef_at(s, i_at) > 0.0);
                if !strict {
                    let why = if has_terms {
                        "has no term with coef > 0 and power > 1, so its cost is not strictly convex and the optimum is not unique"
                    } else {
                        "has no terms at all (an agent numbering must not skip indices)"
                    };
                    return Err(AimdError::input(
                        "separable polynomial costs",
                        format!("agent {i}, resource {j} {why}"),
                    ));
                }
            }
        }
        Ok(())
    }

    /// Number of agents.
    pub fn n_agents(&self) -> usize {
        self.n
    }

    /// Number of resources.
    pub fn n_resources(&self) -> usize {
        self.m
    }

    /// The costs of the given agents only, renumbered `0..agents.len()` in the order given.
    pub fn subset(&self, agents: &[usize]) -> Result<Self> {
        let mut terms = Vec::new();
        for (new, &i) in agents.iter().enumerate() {
            if i >= self.n {
                return Err(AimdError::parameter(
                    "agents",
                    i,
                    format!("an agent index in 0..{}", self.n),
                ));
            }
            if !self.stored().contains(&i) {
                return Err(AimdError::input(
                    "agents",
                    format!(
                        "agent {i} is not among the agents whose costs are held here ({:?}, a window)",
                        self.stored()
                    ),
                ));
            }
            for j in 0..self.m {
                terms.extend(self.piece_terms(i, j).map(|(coef, power)| Term {
                    agent: new,
                    resource: j,
                    coef,
                    power,
                }));
            }
        }
        Self::from_terms(agents.len(), self.m, &terms)
    }

    /// All non-zero terms (of the agents held), ordered by resource, power, agent.
    pub fn terms(&self) -> Vec<Term> {
        let mut out = Vec::new();
        for (j, r) in self.per_resource.iter().enumerate() {
            for s in &r.slots {
                let coef = self.view(s, 0..self.len);
                for i in 0..self.len {
                    let c = coef.at(i);
                    if c != 0.0 {
                        out.push(Term {
                            agent: self.first + i,
                            resource: j,
                            coef: c,
                            power: s.power,
                        });
                    }
                }
            }
        }
        out
    }

    /// The terms `(coef, power)` of one agent in one resource (zero coefficients skipped).
    pub fn piece_terms(&self, agent: usize, resource: usize) -> impl Iterator<Item = (f64, f64)> + '_ {
        let at = self.at(agent);
        self.per_resource[resource]
            .slots
            .iter()
            .map(move |s| (self.coef_at(s, at), s.power))
            .filter(|&(c, _)| c != 0.0)
    }

    /// The distinct powers used in `resource` (its slots), ascending.
    pub fn powers(&self, resource: usize) -> Vec<f64> {
        self.per_resource[resource].slots.iter().map(|s| s.power).collect()
    }

    /// The per-agent coefficients of `power` in `resource` (`None` if no agent uses it), of
    /// the agents held ([`stored`](Self::stored)), from the first of them; stored or looked
    /// up from the agents' codes ([`is_compact`](Self::is_compact)), the same values.
    ///
    /// ```
    /// # use aimd_core::Tourist;
    /// let t = Tourist::generate(3, 1)?;
    /// let f = t.costs()?;
    /// let a: Vec<f64> = f.coefficients(0, 2.0).unwrap().iter().collect();
    /// assert_eq!(a.len(), 3); // agents of type 3 have no x1^2 term: a zero there
    /// # Ok::<(), aimd_core::AimdError>(())
    /// ```
    pub fn coefficients(&self, resource: usize, power: f64) -> Option<Coefficients<'_>> {
        self.coefficients_of(resource, power, self.stored())
    }

    /// [`coefficients`](Self::coefficients) of the global `agents` (within the agents held).
    pub(crate) fn coefficients_of(
        &self,
        resource: usize,
        power: f64,
        agents: Range<usize>,
    ) -> Option<Coefficients<'_>> {
        let local = self.local(agents);
        self.per_resource[resource]
            .slots
            .iter()
            .find(|s| s.power == power)
            .map(|s| Coefficients(self.view(s, local)))
    }

    /// Whether `f'_ij(x) / x` of `resource` is a polynomial (every power an integer >= 2),
    /// so that [`piece_ratio`](Self::piece_ratio) evaluates it without dividing.
    pub fn ratio_is_polynomial(&self, resource: usize) -> bool {
        self.per_resource[resource]
            .slots
            .iter()
            .all(|s| matches!(s.ratio_exp, Exponent::Int(_)))
    }

    /// `f'_ij(x) / x = sum_t p_t c_t x^(p_t - 2)` of one agent, evaluated without a division
    /// (summed in slot order, as the engine does), or `None` when some power of the resource
    /// is not an integer >= 2. At `x = 0` it is the limit of SPEC.md section 4, twice the
    /// quadratic coefficient ([`piece_ratio_at_zero`](SeparableCost::piece_ratio_at_zero)).
    pub fn piece_ratio(&self, agent: usize, resource: usize, x: f64) -> Option<f64> {
        let at = self.at(agent);
        self.ratio_is_polynomial(resource).then(|| {
            self.per_resource[resource]
                .slots
                .iter()
                .map(|s| s.power * self.coef_at(s, at) * s.ratio_exp.pow(x))
                .sum()
        })
    }

    /// Whether [`ratio_column`](Self::ratio_column) evaluates `resource`'s ratios (a fused
    /// family, or every power an integer >= 2).
    #[inline]
    pub(crate) fn has_ratio_column(&self, resource: usize) -> bool {
        self.per_resource[resource].fused.is_some() || self.ratio_is_polynomial(resource)
    }

    /// [`piece_ratio`](Self::piece_ratio) of the agents `agents` at `x` into `out`, one loop
    /// per slot; `false` (and `out` untouched) when the resource's ratio is not a polynomial.
    /// Inlined into each instruction-set copy of the chunk (`chunk.rs`).
    #[inline(always)]
    pub(crate) fn ratio_column(&self, resource: usize, agents: Range<usize>, x: &[f64], out: &mut [f64]) -> bool {
        let r = &self.per_resource[resource];
        let agents = self.local(agents);
        // A fused family has integer powers only (`FusedRatio::of`): its ratio is a
        // polynomial, so the slot scan of `ratio_is_polynomial` is skipped on that path.
        if let Some(f) = &r.fused {
            match &f.dense {
                Some(d) => {
                    // Sliced in line, not by a closure: LLVM kept that closure out of line,
                    // three calls per chunk on a small population's hot path.
                    let (len, at) = (self.len, agents);
                    let cols = [
                        &d[at.start..at.end],
                        &d[len + at.start..len + at.end],
                        &d[2 * len + at.start..2 * len + at.end],
                    ];
                    super::powers::fused_ratio_dense(f.exps, cols, x, out);
                }
                None => {
                    let codes = &self.codes[agents];
                    super::powers::fused_ratio(
                        f.exps,
                        &f.factors,
                        f.fields,
                        #[cfg(target_arch = "x86_64")]
                        f.v3,
                        codes,
                        x,
                        out,
                    );
                }
            }
            return true;
        }
        if !self.ratio_is_polynomial(resource) {
            return false;
        }
        match r.slots.split_first() {
            None => out.fill(0.0),
            Some((first, rest)) => {
                set_scaled_powers(first.ratio_exp, first.power, self.view(first, agents.clone()), x, out);
                for s in rest {
                    add_scaled_powers(s.ratio_exp, s.power, self.view(s, agents.clone()), x, out);
                }
            }
        }
        true
    }

    /// How the fused ratio of `resource` shares its fields, if the resource has one.
    #[cfg(test)]
    pub(crate) fn fused_fields(&self, resource: usize) -> Option<Fields> {
        self.per_resource[resource].fused.as_ref().map(|f| f.fields)
    }

    /// The same family with every fused ratio in the baseline loop (as on a CPU without AVX2).
    #[cfg(test)]
    pub(crate) fn without_avx2(&self) -> Self {
        let mut f = self.clone();
        for r in &mut f.per_resource {
            if let Some(fused) = &mut r.fused {
                #[cfg(target_arch = "x86_64")]
                {
                    fused.v3 = None;
                }
                let _ = fused;
            }
        }
        f
    }

    /// Bytes of coefficient data read per agent when the gradient of `resource` is evaluated:
    /// 8 per dense slot, and the agent's 4-byte code for a compact family (each slot's loop
    /// reads it again, but from L1: a chunk's codes are 8 KB), or the 24 bytes of its decoded
    /// columns where a small compact family keeps them ([`bytes_per_agent`](Self::bytes_per_agent)).
    pub fn gradient_bytes_per_agent(&self, resource: usize) -> usize {
        let r = &self.per_resource[resource];
        match r.decoded_bytes_per_agent() {
            0 => coefficient_bytes(r.slots.iter()),
            decoded => decoded,
        }
    }
}

impl SeparableCost for SeparablePolynomial {
    fn partial_column(&self, resource: usize, agents: Range<usize>, x: &[f64], out: &mut [f64]) {
        out.fill(0.0);
        let agents = self.local(agents);
        for s in &self.per_resource[resource].slots {
            add_scaled_powers(s.grad_exp, s.power, self.view(s, agents.clone()), x, out);
        }
    }

    fn piece_cost(&self, agent: usize, resource: usize, x: f64) -> f64 {
        let at = self.at(agent);
        self.per_resource[resource]
            .slots
            .iter()
            .map(|s| self.coef_at(s, at) * s.cost_exp.pow(x))
            .sum()
    }

    fn piece_derivative(&self, agent: usize, resource: usize, x: f64) -> f64 {
        let at = self.at(agent);
        self.per_resource[resource]
            .slots
            .iter()
            .map(|s| s.power * self.coef_at(s, at) * s.grad_exp.pow(x))
            .sum()
    }

    fn piece_second_derivative(&self, agent: usize, resource: usize, x: f64) -> f64 {
        self.per_resource[resource]
            .slots
            .iter()
            .filter(|s| s.power != 1.0)
            .map(|s| s.power * (s.power - 1.0) * self.coef_at(s, self.at(agent)) * s.hess_exp.pow(x))
            .sum()
    }

    fn piece_ratio_at_zero(&self, agent: usize, resource: usize) -> Option<f64> {
        // f'(x)/x = sum c p x^(p-2): finite at 0+ only if no term has p < 2;
        // the p = 2 terms contribute 2c, the p > 2 terms vanish.
        let mut limit = 0.0;
        let at = self.at(agent);
        for s in &self.per_resource[resource].slots {
            let c = self.coef_at(s, at);
            if c == 0.0 {
                continue;
            }
            if s.power < 2.0 {
                return None;
            }
            if s.power == 2.0 {
                limit += 2.0 * c;
            }
        }
        Some(limit)
    }
}

impl Cost for SeparablePolynomial {
    fn cost_block(&self, agents: Range<usize>, x: Columns<'_>, out: &mut [f64]) -> Result<()> {
        out.fill(0.0);
        let agents = self.local(agents);
        for (j, r) in self.per_resource.iter().enumerate() {
            let xj = x.column(j);
            for s in &r.slots {
                add_scaled_powers(s.cost_exp, 1.0, self.view(s, agents.clone()), xj, out);
            }
        }
        Ok(())
    }
}

impl Gradient for SeparablePolynomial {
    fn gradient_block(&self, agents: Range<usize>, x: Columns<'_>, mut out: ColumnsMut<'_>) -> Result<()> {
        for j in 0..self.m {
            self.partial_column(j, agents.clone(), x.column(j), out.column_mut(j));
        }
        Ok(())
    }

    fn gradient_ratio_at_zero(&self, agent: usize, resource: usize, _x: Columns<'_>) -> Option<f64> {
        self.piece_ratio_at_zero(agent, resource)
    }
}

/// The per-agent coefficients of one slot ([`SeparablePolynomial::coefficients`]): stored
/// one per agent, or looked up from each agent's compact code; read them by index or in order.
#[derive(Debug, Clone, Copy)]
pub struct Coefficients<'a>(CoefView<'a>);

impl<'a> Coefficients<'a> {
    /// Number of agents.
    pub fn len(&self) -> usize {
        self.0.len()
    }

    /// Whether there are no agents (a window of none).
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

/// That `agents` is a range of the `n` agents, the window a cost family may hold
/// (`context` names the input in the error).
pub(crate) fn check_window(context: &str, n: usize, agents: &Range<usize>) -> Result<()> {
    if agents.start > agents.end || agents.end > n {
        return Err(AimdError::input(
            context,
            format!(
                "the window {}..{} is not a range of the {n} agents",
                agents.start, agents.end
            ),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn t(agent: usize, resource: usize, coef: f64, power: f64) -> Term {
        Term {
            agent,
            resource,
            coef,
            power,
        }
    }

    /// A field's products factor only where every value and type gives the table's bits.
    #[test]
    fn a_field_factors_only_where_every_entry_is_the_product() {
        let mut table = [0.0; CODE_TABLE];
        for v in 0..32usize {
            for (t, m) in [1.5, 0.25, 0.0, 3.0].into_iter().enumerate() {
                table[v << 2 | t] = m * v as f64;
            }
        }
        let field = |table: [f64; CODE_TABLE], low| CodeField {
            shift: 5,
            mask: 0x1f << 2,
            low,
            table: Arc::new(table),
        };
        let f = field(table, 3).factor(4.0).unwrap();
        assert_eq!((f.pos, f.mask, f.mult), (7, 0x1f, [6.0, 1.0, 0.0, 12.0]));
        assert_eq!(f.scaled, [6.0 / 128.0, 1.0 / 128.0, 0.0, 12.0 / 128.0]);
        for code in [0u32, 1, 2 | 17 << 7, 3 | 31 << 7 | 0xabc << 12] {
            let v = f64::from((code >> 7) & 31);
            assert_eq!(
                f.at(code),
                4.0 * table[(code as usize >> 5 & 0x7c) | (code & 3) as usize]
            );
            assert_eq!(f.at(code), f.mult[(code & 3) as usize] * v);
        }
        // One entry off by an ulp, or no type bits: no factor.
        let mut off = table;
        off[29 << 2 | 1] = f64::from_bits(off[29 << 2 | 1].to_bits() + 1);
        assert!(field(off, 3).factor(4.0).is_none());
        assert!(field(table, 0).factor(4.0).is_none());
        // A field reaching bit 31 cannot be permuted by the type in its 64-bit lane.
        let high = CodeField {
            shift: 25,
            ..field(table, 3)
        };
        assert!(high.factor(4.0).is_none());
    }

    #[test]
    fn merges_equal_powers_and_evaluates() {
        let f = SeparablePolynomial::from_terms(
            2,
            2,
            &[
                t(0, 0, 1.0, 2.0),
                t(0, 0, 2.0, 2.0),
                t(0, 1, 1.0, 2.5),
                t(1, 0, 4.0, 4.0),
                t(1, 1, 1.0, 1.0),
                t(1, 1, 1.0, 3.0),
            ],
        )
        .unwrap();
        assert_eq!(f.powers(0), vec![2.0, 4.0]);
        assert_eq!(f.coefficients(0, 2.0).unwrap().to_vec(), [3.0, 0.0]);
        let x = [2.0, 0.5, 4.0, 2.0]; // agent 0: (2, 4); agent 1: (0.5, 2)
        let mut c = [0.0; 2];
        f.cost_block(0..2, Columns::new(&x, 2), &mut c).unwrap();
        assert!((c[0] - (3.0 * 4.0 + 4f64.powf(2.5))).abs() < 1e-12);
        assert!((c[1] - (4.0 * 0.0625 + 2.0 + 8.0)).abs() < 1e-12);
        let mut g = [0.0; 4];
        f.gradient_block(0..2, Columns::new(&x, 2), ColumnsMut::new(&mut g, 2))
            .unwrap();
        assert_eq!(g[0], 12.0);
        assert!((g[1] - 16.0 * 0.125).abs() < 1e-15);
        assert!((g[2] - 2.5 * 4f64.powf(1.5)).abs() < 1e-12);
        assert_eq!(g[3], 1.0 + 12.0);
        assert_eq!(f.piece_derivative(1, 1, 2.0), 13.0);
        assert_eq!(f.piece_second_derivative(1, 1, 2.0), 12.0);
        assert_eq!(f.piece_ratio_at_zero(0, 0), Some(6.0));
        assert_eq!(f.piece_ratio_at_zero(1, 0), Some(0.0));
        assert_eq!(f.piece_ratio_at_zero(0, 1), Some(0.0)); // 2.5 x^1.5 / x -> 0
        assert_eq!(f.piece_ratio_at_zero(1, 1), None); // the linear term: 1 / x -> inf
    }

    #[test]
    fn ratio_is_the_derivative_over_x_without_division() {
        let f = SeparablePolynomial::from_terms(
            2,
            2,
            &[
                t(0, 0, 3.0, 2.0),
                t(0, 0, 1.5, 6.0),
                t(1, 0, 4.0, 4.0),
                t(0, 1, 1.0, 2.5),
                t(1, 1, 1.0, 3.0),
            ],
        )
        .unwrap();
        assert!(f.ratio_is_polynomial(0) && !f.ratio_is_polynomial(1));
        for &x in &[0.3, 1.0, 2.7] {
            for i in 0..2 {
                let r = f.piece_ratio(i, 0, x).unwrap();
                let want = f.piece_derivative(i, 0, x) / x;
                assert!(
                    (r - want).abs() <= 1e-14 * want.abs(),
                    "agent {i}, x {x}: {r} vs {want}"
                );
            }
        }
        assert_eq!(f.piece_ratio(0, 0, 0.0), f.piece_ratio_at_zero(0, 0));
        assert_eq!(f.piece_ratio(1, 0, 0.0), Some(0.0));
        assert_eq!(f.piece_ratio(0, 1, 1.0), None);
        let x = [0.0, 1.7];
        let mut out = [9.0; 2];
        assert!(f.ratio_column(0, 0..2, &x, &mut out));
        assert_eq!(
            out,
            [f.piece_ratio(0, 0, 0.0).unwrap(), f.piece_ratio(1, 0, 1.7).unwrap()]
        );
        assert!(!f.ratio_column(1, 0..2, &x, &mut out));
    }

    #[test]
    fn slots_build_the_same_family_as_terms() {
        let terms = [
            t(0, 0, 3.0, 2.0),
            t(1, 0, 4.0, 4.0),
            t(0, 1, 1.0, 2.5),
            t(1, 1, 1.0, 3.0),
            t(1, 1, 2.0, 3.0),
        ];
        let a = SeparablePolynomial::from_terms(2, 2, &terms).unwrap();
        let b = SeparablePolynomial::from_slots(
            2,
            vec![
                vec![(4.0, vec![0.0, 4.0]), (2.0, vec![3.0, 0.0])],
                vec![(3.0, vec![0.0, 1.0]), (2.5, vec![1.0, 0.0]), (3.0, vec![0.0, 2.0])],
            ],
        )
        .unwrap();
        assert_eq!(a.terms(), b.terms());
        for j in 0..2 {
            assert_eq!(a.powers(j), b.powers(j));
        }
        let e = SeparablePolynomial::from_slots(2, vec![vec![(2.0, vec![1.0])]]).unwrap_err();
        assert!(e.to_string().contains("slots[0][0].coefficients = 1 values"), "{e}");
        let e = SeparablePolynomial::from_slots(1, vec![vec![(2.0, vec![-1.0])]]).unwrap_err();
        assert!(e.to_string().contains("slots[0][0].coefficients[0] = -1"), "{e}");
        let e = SeparablePolynomial::from_slots(1, vec![vec![(0.5, vec![1.0])]]).unwrap_err();
        assert!(e.to_string().contains("slots[0][0].power = 0.5"), "{e}");
        let e = SeparablePolynomial::from_slots(1, vec![vec![(1.0, vec![1.0])]]).unwrap_err();
        assert!(e.to_string().contains("not strictly convex"), "{e}");
    }

    #[test]
    fn rejects_bad_terms() {
        let e = SeparablePolynomial::from_terms(1, 1, &[t(0, 0, -1.0, 2.0)]).unwrap_err();
        assert!(e.to_string().contains("terms[0].coef = -1"), "{e}");
        let e = SeparablePolynomial::from_terms(1, 1, &[t(0, 0, 1.0, 0.5)]).unwrap_err();
        assert!(e.to_string().contains("terms[0].power = 0.5"), "{e}");
        let e = SeparablePolynomial::from_terms(1, 1, &[t(0, 0, f64::NAN, 2.0)]).unwrap_err();
        assert!(e.to_string().contains("coef = NaN"), "{e}");
        let e = SeparablePolynomial::from_terms(1, 1, &[t(3, 0, 1.0, 2.0)]).unwrap_err();
        assert!(e.to_string().contains("terms[0].agent = 3"), "{e}");
        let e = SeparablePolynomial::from_terms(2, 1, &[t(0, 0, 1.0, 2.0)]).unwrap_err();
        assert!(e.to_string().contains("agent 1, resource 0 has no terms"), "{e}");
        let e = SeparablePolynomial::from_terms(1, 1, &[t(0, 0, 0.0, 2.0), t(0, 0, 1.0, 1.0)]).unwrap_err();
        assert!(e.to_string().contains("not strictly convex"), "{e}");
    }
}
