//! [`SeparablePolynomial`] and how a family is built: from terms, from power slots or from
//! compact codes, checked for strict convexity, and cut to a span or a subset of its agents.

use super::storage::*;
use crate::cost::powers::{CODE_TABLE, Coded, CoefView};
use crate::error::{AimdError, Result};
use std::ops::Range;

/// Separable polynomial costs for `n` agents and `m` resources.
///
/// A family may hold the coefficients of a span of its agents only (`stored()`, see
/// [`span`](Self::span)): one rank of a sharded run keeps its own agents' costs. It is
/// then evaluated for those agents only (indices stay global); asking for any other agent
/// is a bug and panics.
#[derive(Debug, Clone)]
pub struct SeparablePolynomial {
    pub(super) n: usize,
    pub(super) m: usize,
    /// The coefficients held are those of the global agents `first..first + len`.
    pub(super) first: usize,
    pub(super) len: usize,
    /// One code per agent held when some slot is [`Coefs::Coded`], else empty.
    pub(super) codes: Vec<u32>,
    pub(super) per_resource: Vec<ResourcePolys>,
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
    pub(super) fn checked(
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
        Self::from_slots_span(n, 0..n, slots)
    }

    /// [`from_slots`](Self::from_slots) holding the global agents `agents` of `n` only: each
    /// slot has one coefficient per agent of `agents`, and the slots are those of the whole
    /// population (the same powers in every span, so every span computes as the whole
    /// family would). Checks are of the span's agents (errors name global agents).
    ///
    /// ```
    /// # use aimd_core::{SeparableCost, SeparablePolynomial};
    /// // Agents 2 and 3 of 4, one resource: 3 x^2 and x^2.
    /// let f = SeparablePolynomial::from_slots_span(4, 2..4, vec![vec![(2.0, vec![3.0, 1.0])]])?;
    /// assert_eq!((f.n_agents(), f.stored()), (4, 2..4));
    /// assert_eq!(f.piece_derivative(2, 0, 1.0), 6.0);
    /// # Ok::<(), aimd_core::AimdError>(())
    /// ```
    pub fn from_slots_span(n: usize, agents: Range<usize>, slots: Vec<Vec<(f64, Vec<f64>)>>) -> Result<Self> {
        let m = slots.len();
        check_span("separable polynomial costs", n, &agents)?;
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
    /// [`from_slots_span`](Self::from_slots_span).
    ///
    /// Errors: a span that is not a range of the `n` agents, a code per agent missing, a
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
        check_span(CTX, n, &agents)?;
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
    pub(super) fn view<'a>(&'a self, s: &'a Slot, local: Range<usize>) -> CoefView<'a> {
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
    pub(super) fn coef_at(&self, s: &Slot, at: usize) -> f64 {
        self.view(s, at..at + 1).at(0)
    }

    /// The same family holding the coefficients of the global agents `agents` only (within
    /// [`stored`](Self::stored)); the slots (powers) stay those of the whole family.
    pub fn span(&self, agents: Range<usize>) -> Result<Self> {
        let held = self.stored();
        if agents.start > agents.end || agents.start < held.start || agents.end > held.end {
            return Err(AimdError::input(
                "separable polynomial costs",
                format!(
                    "the span {}..{} is not within the agents held, {}..{}",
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
    /// [`span`](Self::span)).
    pub fn stored(&self) -> Range<usize> {
        self.first..self.first + self.len
    }

    /// Where the global `agents` are in the coefficient vectors.
    #[inline]
    pub(super) fn local(&self, agents: Range<usize>) -> Range<usize> {
        agents.start - self.first..agents.end - self.first
    }

    /// Where global agent `agent` is in the coefficient vectors.
    #[inline]
    pub(super) fn at(&self, agent: usize) -> usize {
        agent - self.first
    }

    pub(super) fn check_strictly_convex(&self) -> Result<()> {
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
                        "agent {i} is not among the agents whose costs are held here ({:?}, a span)",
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
}
