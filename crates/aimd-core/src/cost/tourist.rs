//! The paper's "tourist attraction" population (docs/model.md section 5).

use super::polynomial::{CodeField, SeparablePolynomial, Term};
use super::powers::CODE_TABLE;
use crate::error::{AimdError, Result};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::ops::Range;
use std::sync::Arc;

/// The powers of the tourist costs per resource: the slots of their polynomials.
const POWERS: [[f64; 3]; 3] = [[2.0, 4.0, 6.0], [2.0, 4.0, 6.0], [2.0, 4.0, 8.0]];

/// Bytes per agent of a drawn population ([`Tourist::generate`]): type and coefficients.
const DRAWN_BYTES_PER_AGENT: u128 = 1 + 16;

/// Bytes per agent of its costs: one compact code (see [`code`]).
const COST_BYTES_PER_AGENT: u128 = 4;

/// Bytes of the costs of `held` agents: their codes, and the decoded columns a small
/// family keeps ([`SeparablePolynomial::bytes_per_agent`]).
fn cost_bytes(held: usize) -> u128 {
    let decoded = if held <= super::polynomial::DENSE_FUSED_MAX_AGENTS {
        3 * 24
    } else {
        0
    };
    (held as u128).saturating_mul(COST_BYTES_PER_AGENT + decoded)
}

/// An agent's code, from bit 0: the type (2 bits: 0, 1, 2 for types 1, 2, 3), then the
/// integers `a` (5 bits), `b` (5), `v` (5), `c` (4), `w` (4), `d` (4), each its value
/// (not its value minus 1), where `v` is `d` for type 3 and `b` otherwise and `w` is `d` for type 3 and
/// `c` otherwise: 29 bits, the whole draw. Each power slot's coefficient is then the type
/// and one of these fields ([`SLOT_FIELD`]), which a table indexes (`field << 2 | type`)
/// and which the fused ratio multiplies in registers (`cost/powers.rs`, `Factor`).
const TYPE_BITS: u32 = 3;
/// Bit position and width of `a, b, v, c, w, d`.
const FIELD_POS: [u32; 6] = [2, 7, 12, 17, 21, 25];
const FIELD_WIDTH: [u32; 6] = [5, 5, 5, 4, 4, 4];
/// Per resource and slot, the field its coefficient is a function of (with the type): RAM's
/// three slots `a`; CPU's `b`, `b` and `v` (`b / 2` for type 1, `d / 6` for type 3); disk's
/// `c`, `w` (`c / 4`, `1.5 c`, `d / 8` for types 1, 2, 3) and `d`.
const SLOT_FIELD: [[usize; 3]; 3] = [[0, 0, 0], [1, 1, 2], [3, 4, 5]];

/// The [`CodeField`] of field `f`: the table index `value << 2 | type`.
fn code_field(f: usize, table: Arc<[f64; CODE_TABLE]>) -> CodeField {
    CodeField {
        shift: FIELD_POS[f] - 2,
        mask: ((1 << FIELD_WIDTH[f]) - 1) << 2,
        low: TYPE_BITS,
        table,
    }
}

/// Which of the paper's three cost types an agent drew.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum TouristType {
    /// `a (x1^2 + x1^4/2) + b (2 x2^4 + x2^6/2) + c (x3^2 + x3^4/4) + d x3^8/8`
    One,
    /// `a x1^2 + b (x2^2 + x2^4/2) + (3/2) c x3^4`
    Two,
    /// `a x1^6/3 + b x2^2 + c x3^2 + d (x2^6/6 + x3^4/8)`
    Three,
}

/// A drawn tourist population: each agent's type and integer coefficients `a, b, c, d`.
#[derive(Debug, Clone, PartialEq)]
pub struct Tourist {
    /// Seed the population was drawn from.
    pub seed: u64,
    /// Cost type per agent.
    pub types: Vec<TouristType>,
    /// `[a, b, c, d]` per agent, `a ~ U{1..25}`, `b ~ U{1..20}`, `c ~ U{1..15}`, `d ~ U{1..10}`.
    pub coefficients: Vec<[u32; 4]>,
}

impl Tourist {
    /// Draws `n` agents from `seed` (ChaCha8; for each agent in order: `a, b, c, d`, then the
    /// type with probability 1/3 each). The same `(n, seed)` always gives the same agents, and
    /// the first `k` agents of a larger draw equal a draw of `k`. A population that would not
    /// fit the [`MemoryLimit`](crate::MemoryLimit) in force is an error (`agents.count`).
    ///
    /// ```
    /// # use aimd_core::Tourist;
    /// let t = Tourist::generate(60, 1)?;
    /// assert_eq!(t.types.len(), 60);
    /// assert!(t.coefficients.iter().all(|c| (1..=25).contains(&c[0]) && (1..=10).contains(&c[3])));
    /// assert_eq!(Tourist::generate(60, 1)?, t);
    /// # Ok::<(), aimd_core::AimdError>(())
    /// ```
    pub fn generate(n: usize, seed: u64) -> Result<Self> {
        if n == 0 {
            return Err(AimdError::parameter("agents.count", n, "an integer >= 1"));
        }
        crate::limits::memory::check("agents.count", n, (n as u128).saturating_mul(DRAWN_BYTES_PER_AGENT))?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut types = Vec::with_capacity(n);
        let mut coefficients = Vec::with_capacity(n);
        for _ in 0..n {
            let (ty, k) = draw(&mut rng);
            coefficients.push(k);
            types.push(ty);
        }
        Ok(Self {
            seed,
            types,
            coefficients,
        })
    }

    /// Number of agents.
    pub fn len(&self) -> usize {
        self.types.len()
    }

    /// Whether the population is empty (never, for a generated one).
    pub fn is_empty(&self) -> bool {
        self.types.is_empty()
    }

    /// Every term of every agent's cost, in agent order: `term(agent, resource, coef, power)`;
    /// resources are RAM (0), CPU (1), disk (2).
    fn for_each_term(&self, mut term: impl FnMut(usize, usize, f64, f64)) {
        for (i, (ty, k)) in self.types.iter().zip(&self.coefficients).enumerate() {
            agent_terms(*ty, k, |resource, coef, power| term(i, resource, coef, power));
        }
    }

    /// The costs of the global agents `agents` of a population of `n` drawn from `seed`,
    /// without drawing the population into memory: every agent's draws are made in order
    /// (the one ChaCha8 stream) and only the span's kept, so the coefficients are those of
    /// `generate(n, seed)?.costs()?.span(agents)`, bit for bit, in memory for the span
    /// only (one rank of a sharded run; `0..n` is the whole population in 4 bytes per agent,
    /// without the 17 of [`generate`](Self::generate)). The memory check is of the span.
    ///
    /// ```
    /// # use aimd_core::Tourist;
    /// let whole = Tourist::generate(5_000, 2)?.costs()?;
    /// let part = Tourist::costs_span(5_000, 2, 2048..4096)?;
    /// assert_eq!(part.terms(), whole.span(2048..4096)?.terms());
    /// assert_eq!((part.n_agents(), part.stored()), (5_000, 2048..4096));
    /// # Ok::<(), aimd_core::AimdError>(())
    /// ```
    pub fn costs_span(n: usize, seed: u64, agents: Range<usize>) -> Result<SeparablePolynomial> {
        if n == 0 {
            return Err(AimdError::parameter("agents.count", n, "an integer >= 1"));
        }
        super::polynomial::check_span("agents", n, &agents)?;
        let held = agents.len();
        crate::limits::memory::check("agents.count", n, cost_bytes(held))?;
        let mut codes = Vec::with_capacity(held);
        let mut used = [[false; 3]; 3];
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for i in 0..n {
            let (ty, k) = draw(&mut rng);
            mark_used(ty, &mut used);
            if agents.contains(&i) {
                codes.push(code(ty, &k));
            }
        }
        compact(n, agents, codes, used)
    }
}

/// Marks the slots an agent of type `ty` uses (every coefficient drawn is at least 1, so
/// each term is non-zero).
fn mark_used(ty: TouristType, used: &mut [[bool; 3]; 3]) {
    agent_terms(ty, &[1; 4], |resource, _, power| {
        used[resource][slot_of(resource, power)] = true
    });
}

/// The compact family of the global agents `agents` of `n` from their codes, with the slots
/// `used` by the whole population, exactly as `from_terms` would build them (ascending
/// powers; a power no agent drew has no slot).
fn compact(n: usize, agents: Range<usize>, codes: Vec<u32>, used: [[bool; 3]; 3]) -> Result<SeparablePolynomial> {
    let tables = tables();
    let slots = (0..3)
        .map(|j| {
            (0..3)
                .filter(|&s| used[j][s])
                .map(|s| (POWERS[j][s], code_field(SLOT_FIELD[j][s], Arc::clone(&tables[j][s]))))
                .collect()
        })
        .collect();
    SeparablePolynomial::from_codes(n, agents, codes, slots)
}

const TYPES: [TouristType; 3] = [TouristType::One, TouristType::Two, TouristType::Three];

/// Per resource and slot, the coefficient every table index `value << 2 | type` stands
/// for: the slot's term of that type with its coefficient (the one [`SLOT_FIELD`] names)
/// equal to `value`, summed from `0.0`, the very operations by which a slot of one
/// coefficient per agent is filled, so the values are the same `f64`s (0 for type index 3).
/// Every value the field's width holds has its entry, drawn or not, so that the fused
/// ratio's check of its products covers each index a code can have.
fn tables() -> [[Arc<[f64; CODE_TABLE]>; 3]; 3] {
    let mut t = [[[0.0f64; CODE_TABLE]; 3]; 3];
    for (j, table) in t.iter_mut().enumerate() {
        for (s, slot) in table.iter_mut().enumerate() {
            for value in 0..1u32 << FIELD_WIDTH[SLOT_FIELD[j][s]] {
                for (ty_bits, &ty) in TYPES.iter().enumerate() {
                    // Every coefficient `value`: the slot's term uses exactly one of them.
                    agent_terms(ty, &[value; 4], |resource, coef, power| {
                        if resource == j && slot_of(j, power) == s {
                            slot[(value as usize) << 2 | ty_bits] += coef;
                        }
                    });
                }
            }
        }
    }
    t.map(|per_slot| per_slot.map(Arc::new))
}

/// One agent's draw as its compact code ([`FIELD_POS`]).
fn code(ty: TouristType, k: &[u32; 4]) -> u32 {
    let [a, b, c, d] = *k;
    let ty_bits = match ty {
        TouristType::One => 0,
        TouristType::Two => 1,
        TouristType::Three => 2,
    };
    let (v, w) = if ty == TouristType::Three { (d, d) } else { (b, c) };
    [a, b, v, c, w, d]
        .iter()
        .zip(FIELD_POS)
        .fold(ty_bits, |code, (&value, pos)| code | value << pos)
}

/// The draw a [`code`] stands for.
#[cfg(test)]
fn decode(code: u32) -> (TouristType, [u32; 4]) {
    let field = |f: usize| (code >> FIELD_POS[f]) & ((1 << FIELD_WIDTH[f]) - 1);
    (
        TYPES[(code & TYPE_BITS) as usize],
        [field(0), field(1), field(3), field(5)],
    )
}

/// One agent's draws from the stream: `a, b, c, d`, then the type with probability 1/3 each.
fn draw(rng: &mut ChaCha8Rng) -> (TouristType, [u32; 4]) {
    let a = rng.random_range(1..=25u32);
    let b = rng.random_range(1..=20u32);
    let c = rng.random_range(1..=15u32);
    let d = rng.random_range(1..=10u32);
    let ty = match rng.random_range(0..3u32) {
        0 => TouristType::One,
        1 => TouristType::Two,
        _ => TouristType::Three,
    };
    (ty, [a, b, c, d])
}

/// Which slot of `resource` holds `power`.
fn slot_of(resource: usize, power: f64) -> usize {
    POWERS[resource]
        .iter()
        .position(|&p| p == power)
        .expect("every tourist power has a slot")
}

/// The terms `t(resource, coef, power)` of one agent's cost; resources are RAM (0), CPU (1),
/// disk (2).
fn agent_terms(ty: TouristType, k: &[u32; 4], mut t: impl FnMut(usize, f64, f64)) {
    let [a, b, c, d] = k.map(f64::from);
    match ty {
        TouristType::One => {
            t(0, a, 2.0);
            t(0, a / 2.0, 4.0);
            t(1, 2.0 * b, 4.0);
            t(1, b / 2.0, 6.0);
            t(2, c, 2.0);
            t(2, c / 4.0, 4.0);
            t(2, d / 8.0, 8.0);
        }
        TouristType::Two => {
            t(0, a, 2.0);
            t(1, b, 2.0);
            t(1, b / 2.0, 4.0);
            t(2, 1.5 * c, 4.0);
        }
        TouristType::Three => {
            t(0, a / 3.0, 6.0);
            t(1, b, 2.0);
            t(1, d / 6.0, 6.0);
            t(2, c, 2.0);
            t(2, d / 8.0, 4.0);
        }
    }
}

impl Tourist {
    /// The terms of every agent's cost; resources are RAM (0), CPU (1), disk (2).
    pub fn terms(&self) -> Vec<Term> {
        let mut out = Vec::with_capacity(self.len() * 6);
        self.for_each_term(|agent, resource, coef, power| {
            out.push(Term {
                agent,
                resource,
                coef,
                power,
            })
        });
        out
    }

    /// The population as separable polynomial costs over 3 resources, held compactly: one
    /// 4-byte code per agent (its type and coefficients), each power slot looking its
    /// coefficient up by a field of that code in a table of a few KB, the same `f64` a
    /// coefficient per agent and slot would hold (4 bytes per agent instead of 72, and no
    /// list of terms, ~260). The family computes bit for bit as
    /// `SeparablePolynomial::from_terms(n, 3, &self.terms())` does.
    ///
    /// Errors: no agents, not one `[a, b, c, d]` per type, or a coefficient outside the
    /// ranges [`generate`](Self::generate) draws from (`coefficients[i].a` in `1..=25`, `b`
    /// in `1..=20`, `c` in `1..=15`, `d` in `1..=10`), or more agents than fit the
    /// [`MemoryLimit`](crate::MemoryLimit) in force.
    pub fn costs(&self) -> Result<SeparablePolynomial> {
        let n = self.len();
        if n == 0 {
            return Err(AimdError::parameter("agents.count", n, "an integer >= 1"));
        }
        if self.coefficients.len() != n {
            return Err(AimdError::parameter(
                "coefficients",
                format!("{} agents", self.coefficients.len()),
                format!("one [a, b, c, d] per agent ({n}, as many as types)"),
            ));
        }
        for (i, k) in self.coefficients.iter().enumerate() {
            for (q, (name, hi)) in [("a", 25), ("b", 20), ("c", 15), ("d", 10)].into_iter().enumerate() {
                if !(1..=hi).contains(&k[q]) {
                    return Err(AimdError::parameter(
                        format!("coefficients[{i}].{name}"),
                        k[q],
                        format!("an integer in 1..={hi}"),
                    ));
                }
            }
        }
        crate::limits::memory::check("agents.count", n, cost_bytes(n))?;
        let mut used = [[false; 3]; 3];
        let codes = self
            .types
            .iter()
            .zip(&self.coefficients)
            .map(|(&ty, k)| {
                mark_used(ty, &mut used);
                code(ty, k)
            })
            .collect();
        compact(n, 0..n, codes, used)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cost::SeparableCost;

    #[test]
    fn prefix_stable_and_types_mixed() {
        let big = Tourist::generate(600, 7).unwrap();
        let small = Tourist::generate(60, 7).unwrap();
        assert_eq!(&big.types[..60], &small.types[..]);
        assert_eq!(&big.coefficients[..60], &small.coefficients[..]);
        for ty in [TouristType::One, TouristType::Two, TouristType::Three] {
            let k = big.types.iter().filter(|&&t| t == ty).count();
            assert!((150..250).contains(&k), "{ty:?}: {k} of 600");
        }
        assert_ne!(Tourist::generate(60, 8).unwrap(), small);
    }

    #[test]
    fn costs_equal_the_costs_from_terms() {
        for n in [1, 2, 5, 300] {
            let t = Tourist::generate(n, 11).unwrap();
            let direct = t.costs().unwrap();
            let from_terms = SeparablePolynomial::from_terms(n, 3, &t.terms()).unwrap();
            assert!(direct.is_compact() && !from_terms.is_compact());
            assert_eq!(from_terms.bytes_per_agent() % 8, 0);
            if n == 300 {
                // Every type drawn: each resource has its three slots, fused and decoded.
                assert_eq!(direct.bytes_per_agent(), 4 + 3 * 24);
                assert!((0..3).all(|j| direct.gradient_bytes_per_agent(j) == 24));
            }
            assert_eq!(direct.terms(), from_terms.terms(), "n = {n}");
            for j in 0..3 {
                assert_eq!(direct.powers(j), from_terms.powers(j), "n = {n}, resource {j}");
            }
            assert_same_numbers(&direct, &from_terms, 0..n);
        }
    }

    #[test]
    fn decoded_columns_compute_as_the_codes_do() {
        // Above the threshold the codes are looked up per agent; a span below it decodes
        // them: the same agents, the same bits.
        let n = super::super::polynomial::DENSE_FUSED_MAX_AGENTS + 1000;
        let coded = Tourist::costs_span(n, 5, 0..n).unwrap();
        let decoded = Tourist::costs_span(n, 5, 2048..6144).unwrap();
        assert_eq!(coded.bytes_per_agent(), 4);
        assert_eq!(decoded.bytes_per_agent(), 4 + 3 * 24);
        assert_eq!(coded.span(2048..6144).unwrap().bytes_per_agent(), 4 + 3 * 24);
        assert_same_numbers(&decoded, &coded, 2048..6144);
    }

    /// Above the threshold every resource's ratio is the fused pass over the codes, in
    /// AVX2 where the CPU has it and in the baseline loop: both give, for every agent, the
    /// bits of the loops per slot over one coefficient per agent (`from_terms`), also for
    /// ranges that start and end off a block of four or eight.
    #[test]
    fn the_fused_pass_over_the_codes_gives_the_slot_loops_bits() {
        use super::super::powers::Fields;
        let n = super::super::polynomial::DENSE_FUSED_MAX_AGENTS + 7_003;
        let t = Tourist::generate(n, 23).unwrap();
        let coded = t.costs().unwrap();
        let baseline = coded.without_avx2();
        let slots = SeparablePolynomial::from_terms(n, 3, &t.terms()).unwrap();
        let fields = [Fields::One, Fields::TwoLast, Fields::Three];
        assert_eq!(
            (0..3).map(|j| coded.fused_fields(j)).collect::<Vec<_>>(),
            fields.map(Some)
        );
        assert!((0..3).all(|j| slots.fused_fields(j).is_none() && baseline.fused_fields(j).is_some()));
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        for x in [0.0, 1e-3, 0.37, 1.0, 2.5, 1e20, 1e50, 1e100, f64::INFINITY] {
            for agents in [0..n, 1..2050, 3..4, 7..27, 100..115, n - 5..n] {
                let xs: Vec<f64> = agents.clone().map(|i| x * (1.0 + (i % 17) as f64 / 7.0)).collect();
                for j in 0..3 {
                    let mut out = [vec![7.0; xs.len()], vec![7.0; xs.len()], vec![7.0; xs.len()]];
                    for (f, o) in [&coded, &baseline, &slots].into_iter().zip(&mut out) {
                        assert!(f.ratio_column(j, agents.clone(), &xs, o));
                    }
                    let want = bits(&out[2]);
                    assert_eq!(bits(&out[0]), want, "AVX2, resource {j}, x {x}, agents {agents:?}");
                    assert_eq!(bits(&out[1]), want, "baseline, resource {j}, x {x}, agents {agents:?}");
                }
            }
        }
    }

    /// Every evaluation of `a` and `b` over `agents` gives the same bits, at points from 0
    /// to where the powers overflow (`0 * inf` is NaN in both).
    fn assert_same_numbers(a: &SeparablePolynomial, b: &SeparablePolynomial, agents: Range<usize>) {
        use crate::columns::{Columns, ColumnsMut};
        use crate::cost::{Cost, Gradient};
        let len = agents.len();
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        for x in [0.0, 1e-3, 0.37, 1.0, 2.5, 1e20, 1e39, 1e50, f64::INFINITY] {
            let xs: Vec<f64> = (0..len).map(|i| x * (1.0 + i as f64 / 7.0)).collect();
            let cols: Vec<f64> = xs.iter().chain(&xs).chain(&xs).copied().collect();
            for j in 0..3 {
                let (mut ra, mut rb) = (vec![7.0; len], vec![7.0; len]);
                assert!(a.ratio_column(j, agents.clone(), &xs, &mut ra));
                assert!(b.ratio_column(j, agents.clone(), &xs, &mut rb));
                assert_eq!(bits(&ra), bits(&rb), "ratio, resource {j}, x {x}");
                a.partial_column(j, agents.clone(), &xs, &mut ra);
                b.partial_column(j, agents.clone(), &xs, &mut rb);
                assert_eq!(bits(&ra), bits(&rb), "gradient, resource {j}, x {x}");
                for (k, i) in agents.clone().enumerate() {
                    let xi = xs[k];
                    let pa = [
                        a.piece_cost(i, j, xi),
                        a.piece_derivative(i, j, xi),
                        a.piece_second_derivative(i, j, xi),
                        a.piece_ratio(i, j, xi).unwrap(),
                    ];
                    let pb = [
                        b.piece_cost(i, j, xi),
                        b.piece_derivative(i, j, xi),
                        b.piece_second_derivative(i, j, xi),
                        b.piece_ratio(i, j, xi).unwrap(),
                    ];
                    assert_eq!(bits(&pa), bits(&pb), "agent {i}, resource {j}, x {xi}");
                    assert_eq!(a.piece_ratio_at_zero(i, j), b.piece_ratio_at_zero(i, j));
                }
                assert_eq!(a.powers(j), b.powers(j));
                for p in a.powers(j) {
                    let ca = a.coefficients_of(j, p, agents.clone()).unwrap();
                    let cb = b.coefficients_of(j, p, agents.clone()).unwrap();
                    assert_eq!((ca.len(), bits(&ca.to_vec())), (cb.len(), bits(&cb.to_vec())));
                }
            }
            let (mut ca, mut cb) = (vec![0.0; len], vec![0.0; len]);
            a.cost_block(agents.clone(), Columns::new(&cols, len), &mut ca).unwrap();
            b.cost_block(agents.clone(), Columns::new(&cols, len), &mut cb).unwrap();
            assert_eq!(bits(&ca), bits(&cb), "cost, x {x}");
            let (mut ga, mut gb) = (vec![0.0; 3 * len], vec![0.0; 3 * len]);
            a.gradient_block(agents.clone(), Columns::new(&cols, len), ColumnsMut::new(&mut ga, len))
                .unwrap();
            b.gradient_block(agents.clone(), Columns::new(&cols, len), ColumnsMut::new(&mut gb, len))
                .unwrap();
            assert_eq!(bits(&ga), bits(&gb), "gradient block, x {x}");
        }
    }

    /// The claim the compact costs rest on: every draw's code names it whole, and each
    /// resource's field looks up, for every slot, the very `f64` a slot of one coefficient
    /// per agent holds (built as `costs` built it before: `0.0 +` each term), over all
    /// 3 x 25 x 20 x 15 x 10 draws.
    #[test]
    fn every_draw_codes_to_its_own_coefficients_bit_for_bit() {
        let tables = tables();
        let mut seen = std::collections::HashSet::new();
        for ty in [TouristType::One, TouristType::Two, TouristType::Three] {
            for a in 1..=25 {
                for b in 1..=20 {
                    for c in 1..=15 {
                        for d in 1..=10 {
                            let k = [a, b, c, d];
                            let code = code(ty, &k);
                            assert_eq!(decode(code), (ty, k), "{code:#x}");
                            assert!(code < 1 << 29, "{code:#x}");
                            assert!(seen.insert(code), "{ty:?} {k:?}: code {code:#x} twice");
                            let mut slot = [[0.0f64; 3]; 3];
                            agent_terms(ty, &k, |j, coef, power| slot[j][slot_of(j, power)] += coef);
                            for j in 0..3 {
                                for s in 0..3 {
                                    let field = code_field(SLOT_FIELD[j][s], Arc::clone(&tables[j][s]));
                                    let index =
                                        super::super::powers::code_index(code, field.shift, field.mask, field.low);
                                    assert_eq!(
                                        field.table[index].to_bits(),
                                        slot[j][s].to_bits(),
                                        "{ty:?} {k:?}, resource {j}, power {}",
                                        POWERS[j][s]
                                    );
                                }
                            }
                        }
                    }
                }
            }
        }
        assert_eq!(seen.len(), 3 * 25 * 20 * 15 * 10);
    }

    #[test]
    fn coefficients_outside_the_draws_are_errors() {
        let mut t = Tourist::generate(4, 1).unwrap();
        t.coefficients[2][1] = 21;
        let e = t.costs().unwrap_err().to_string();
        assert!(e.contains("coefficients[2].b = 21") && e.contains("1..=20"), "{e}");
        t.coefficients[2][1] = 0;
        assert!(t.costs().unwrap_err().to_string().contains("coefficients[2].b = 0"));
        t.coefficients.pop();
        let e = t.costs().unwrap_err().to_string();
        assert!(e.contains("coefficients = 3 agents"), "{e}");
    }

    #[test]
    fn a_window_streams_the_same_draws_as_the_whole_population() {
        for (n, spans) in [
            (1usize, vec![0..1, 0..0, 1..1]),
            (3, vec![0..3, 1..2, 2..3]),
            (5_000, vec![0..2048, 2048..4096, 4096..5000, 0..5000, 5000..5000]),
        ] {
            let whole = Tourist::generate(n, 17).unwrap().costs().unwrap();
            for w in spans {
                let part = Tourist::costs_span(n, 17, w.clone()).unwrap();
                let want = whole.span(w.clone()).unwrap();
                assert_eq!((part.n_agents(), part.stored()), (n, w.clone()));
                assert_eq!(part.terms(), want.terms(), "n = {n}, span {w:?}");
                for j in 0..3 {
                    // The slots are the whole population's, in every span.
                    assert_eq!(part.powers(j), whole.powers(j), "n = {n}, span {w:?}, resource {j}");
                }
                for i in w.clone() {
                    for j in 0..3 {
                        assert_eq!(
                            part.piece_derivative(i, j, 0.7).to_bits(),
                            whole.piece_derivative(i, j, 0.7).to_bits(),
                            "agent {i}"
                        );
                    }
                }
                // And computes as the dense family of the span does.
                let dense = SeparablePolynomial::from_terms(n, 3, &whole.terms()).unwrap();
                assert_same_numbers(&part, &dense, w.clone());
                assert_same_numbers(&want, &dense, w.clone());
            }
        }
        assert!(Tourist::costs_span(10, 1, 5..11).is_err());
        assert!(Tourist::costs_span(0, 1, 0..0).is_err());
    }

    #[test]
    fn costs_follow_the_paper() {
        let t = Tourist::generate(30, 3).unwrap();
        let f = t.costs().unwrap();
        let x: [f64; 3] = [0.7, 1.3, 0.4];
        for i in 0..t.len() {
            let [a, b, c, d] = t.coefficients[i].map(f64::from);
            let (x1, x2, x3) = (x[0], x[1], x[2]);
            let want = match t.types[i] {
                TouristType::One => {
                    a * (x1.powi(2) + x1.powi(4) / 2.0)
                        + b * (2.0 * x2.powi(4) + x2.powi(6) / 2.0)
                        + c * (x3.powi(2) + x3.powi(4) / 4.0)
                        + d * x3.powi(8) / 8.0
                }
                TouristType::Two => a * x1.powi(2) + b * (x2.powi(2) + x2.powi(4) / 2.0) + 1.5 * c * x3.powi(4),
                TouristType::Three => {
                    a * x1.powi(6) / 3.0 + b * x2.powi(2) + c * x3.powi(2) + d * (x2.powi(6) / 6.0 + x3.powi(4) / 8.0)
                }
            };
            let got: f64 = (0..3).map(|j| f.piece_cost(i, j, x[j])).sum();
            assert!((got - want).abs() < 1e-12 * want, "agent {i}: {got} vs {want}");
        }
    }
}
