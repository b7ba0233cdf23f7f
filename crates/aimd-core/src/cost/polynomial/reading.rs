//! Reading a [`SeparablePolynomial`]: its terms, powers and coefficients, its cost, gradient
//! and ratio `f'(x)/x` over blocks of agents, and the cost traits it implements.

use super::family::SeparablePolynomial;
use super::storage::*;
use crate::columns::{Columns, ColumnsMut};
use crate::cost::powers::{Exponent, add_scaled_powers, set_scaled_powers};
use crate::cost::{Cost, Gradient, SeparableCost};
use crate::error::Result;
use std::ops::Range;

impl SeparablePolynomial {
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
                    crate::cost::powers::fused_ratio_dense(f.exps, cols, x, out);
                }
                None => {
                    let codes = &self.codes[agents];
                    crate::cost::powers::fused_ratio(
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
    pub(crate) fn fused_fields(&self, resource: usize) -> Option<crate::cost::powers::Fields> {
        self.per_resource[resource].fused.as_ref().map(|f| f.fields)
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
