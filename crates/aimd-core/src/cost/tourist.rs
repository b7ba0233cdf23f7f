//! The paper's "tourist attraction" population (docs/model.md section 5).

use super::polynomial::{SeparablePolynomial, Term};
use crate::error::{AimdError, Result};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::ops::Range;

/// The powers of the tourist costs per resource: the slots of their polynomials.
const POWERS: [[f64; 3]; 3] = [[2.0, 4.0, 6.0], [2.0, 4.0, 6.0], [2.0, 4.0, 8.0]];

/// Peak bytes per agent while a population is drawn and turned into costs: type and
/// coefficients, then 9 power slots of 8 bytes (rounded up).
const BYTES_PER_AGENT: u128 = 1 + 16 + 9 * 8 + 7;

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
        crate::memory::check("agents.count", n, (n as u128).saturating_mul(BYTES_PER_AGENT))?;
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
    /// (the one ChaCha8 stream) and only the window's kept, so the coefficients are those of
    /// `generate(n, seed)?.costs()?.window(agents)`, bit for bit, in memory for the window
    /// only (one rank of a sharded run). The memory check is of the window.
    ///
    /// ```
    /// # use aimd_core::Tourist;
    /// let whole = Tourist::generate(5_000, 2)?.costs()?;
    /// let part = Tourist::costs_window(5_000, 2, 2048..4096)?;
    /// assert_eq!(part.terms(), whole.window(2048..4096)?.terms());
    /// assert_eq!((part.n_agents(), part.stored()), (5_000, 2048..4096));
    /// # Ok::<(), aimd_core::AimdError>(())
    /// ```
    pub fn costs_window(n: usize, seed: u64, agents: Range<usize>) -> Result<SeparablePolynomial> {
        if n == 0 {
            return Err(AimdError::parameter("agents.count", n, "an integer >= 1"));
        }
        super::polynomial::check_window("agents", n, &agents)?;
        let held = agents.len();
        crate::memory::check("agents.count", n, (held as u128).saturating_mul(BYTES_PER_AGENT))?;
        let mut slots: Vec<Vec<(f64, Vec<f64>)>> = POWERS
            .iter()
            .map(|ps| ps.iter().map(|&p| (p, vec![0.0; held])).collect())
            .collect();
        let mut used = [[false; 3]; 3];
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for i in 0..n {
            let (ty, k) = draw(&mut rng);
            let mine = agents.contains(&i);
            agent_terms(ty, &k, |resource, coef, power| {
                let s = slot_of(resource, power);
                used[resource][s] = true;
                if mine {
                    slots[resource][s].1[i - agents.start] += coef;
                }
            });
        }
        retain_used(&mut slots, used);
        SeparablePolynomial::from_slots_window(n, agents, slots)
    }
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

/// Drops the slots no agent of the population used, exactly as `from_terms` would build them.
fn retain_used(slots: &mut [Vec<(f64, Vec<f64>)>], used: [[bool; 3]; 3]) {
    for (list, used) in slots.iter_mut().zip(used) {
        let mut s = 0;
        list.retain(|_| {
            s += 1;
            used[s - 1]
        });
    }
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

    /// The population as separable polynomial costs over 3 resources, built straight into
    /// the cost's coefficient slots (no list of terms: 72 bytes per agent, not ~260).
    pub fn costs(&self) -> Result<SeparablePolynomial> {
        let n = self.len();
        let mut slots: Vec<Vec<(f64, Vec<f64>)>> = POWERS
            .iter()
            .map(|ps| ps.iter().map(|&p| (p, vec![0.0; n])).collect())
            .collect();
        let mut used = [[false; 3]; 3];
        self.for_each_term(|agent, resource, coef, power| {
            let s = slot_of(resource, power);
            slots[resource][s].1[agent] += coef;
            used[resource][s] = true;
        });
        // A power no agent drew has no slot, exactly as `from_terms` would build it.
        retain_used(&mut slots, used);
        SeparablePolynomial::from_slots(n, slots)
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
            assert_eq!(direct.terms(), from_terms.terms(), "n = {n}");
            for j in 0..3 {
                assert_eq!(direct.powers(j), from_terms.powers(j), "n = {n}, resource {j}");
            }
        }
    }

    #[test]
    fn a_window_streams_the_same_draws_as_the_whole_population() {
        for (n, windows) in [
            (1usize, vec![0..1, 0..0, 1..1]),
            (3, vec![0..3, 1..2, 2..3]),
            (5_000, vec![0..2048, 2048..4096, 4096..5000, 0..5000, 5000..5000]),
        ] {
            let whole = Tourist::generate(n, 17).unwrap().costs().unwrap();
            for w in windows {
                let part = Tourist::costs_window(n, 17, w.clone()).unwrap();
                let want = whole.window(w.clone()).unwrap();
                assert_eq!((part.n_agents(), part.stored()), (n, w.clone()));
                assert_eq!(part.terms(), want.terms(), "n = {n}, window {w:?}");
                for j in 0..3 {
                    // The slots are the whole population's, in every window.
                    assert_eq!(part.powers(j), whole.powers(j), "n = {n}, window {w:?}, resource {j}");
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
            }
        }
        assert!(Tourist::costs_window(10, 1, 5..11).is_err());
        assert!(Tourist::costs_window(0, 1, 0..0).is_err());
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
