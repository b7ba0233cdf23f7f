//! Agents that come and go: a schedule of joins and leaves applied at step boundaries.
//!
//! A leaving agent's demand is released at once (its `x` becomes 0 before the control unit
//! observes the step) and it stops updating; its last average is kept for reporting but it
//! no longer counts in any metric. A joining agent starts at zero, and its running average
//! is over its own life: joined at step `s`, `xbar_i(k) = (1/(k-s+1)) sum_{l=s..k} x_i(l)`.

use crate::error::{AimdError, Result};
use serde::{Deserialize, Serialize};

/// Bytes per scheduled join or leave: the schedule (with the slack of a growing vector), the
/// ordered copy the checks make and the engine's own list.
pub(crate) const PER_CHANGE: u128 = 24 * 2 + 32 + 24;

/// Whether an agent joins or leaves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ChangeKind {
    /// The agent starts participating, from zero demand.
    Join,
    /// The agent stops participating; its demand is released.
    Leave,
}

/// One scheduled change: `agent` joins or leaves at step `step`, i.e. the state `x(step)`
/// (what records and traces of that step show, and what the control unit observes next)
/// already has the change.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct PopulationChange {
    /// The step at whose start the change applies (`>= 1`).
    pub step: u64,
    /// The agent (0-based).
    pub agent: usize,
    /// Join or leave.
    pub kind: ChangeKind,
}

/// Who participates when: agents absent at step 0 and the scheduled changes, or a random
/// churn that is drawn into them over the steps the run carries out (see
/// [`PopulationSchedule::drawn`]).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PopulationSchedule {
    /// Agents not participating at step 0 (they may join later).
    #[serde(default)]
    pub absent_at_start: Vec<usize>,
    /// Joins and leaves, in any order (applied in step order, then in the order given).
    #[serde(default)]
    pub changes: Vec<PopulationChange>,
    /// Random churn, drawn when the run starts over its `steps` (then the lists above are
    /// empty): a `--steps` override or `steps=` argument changes what is drawn, and nothing
    /// is drawn (or allocated) for a run that is only validated.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub random: Option<RandomChurn>,
}

impl PopulationSchedule {
    /// Whether the population is fixed (no absent agents, no changes): the engine then takes
    /// its fixed-population path, which costs nothing extra.
    pub fn is_fixed(&self) -> bool {
        self.absent_at_start.is_empty() && self.changes.is_empty() && self.random.is_none()
    }

    /// The schedule with any random churn drawn over `steps` steps for `n` agents (after a
    /// memory check of its expected size); an explicit schedule as it is.
    pub fn drawn(&self, n: usize, steps: u64) -> Result<std::borrow::Cow<'_, Self>> {
        match &self.random {
            None => Ok(std::borrow::Cow::Borrowed(self)),
            Some(r) => Ok(std::borrow::Cow::Owned(r.schedule(n, steps)?)),
        }
    }

    /// Checks indices and consistency (no join of a present agent, no leave of an absent
    /// one) for `n` agents.
    pub fn validate(&self, n: usize) -> Result<()> {
        if let Some(random) = &self.random {
            if !(self.absent_at_start.is_empty() && self.changes.is_empty()) {
                return Err(AimdError::parameter(
                    "population.random",
                    "given with leave/join lists",
                    "either explicit leave/join lists or random, not both",
                ));
            }
            return random.validate(n);
        }
        if self.is_fixed() {
            return Ok(());
        }
        let mut present = vec![true; n];
        for (k, &a) in self.absent_at_start.iter().enumerate() {
            let name = format!("population.absent_at_start[{k}]");
            if a >= n {
                return Err(AimdError::parameter(name, a, format!("an agent index in 0..{n}")));
            }
            if !present[a] {
                return Err(AimdError::parameter(name, a, "an agent not already listed"));
            }
            present[a] = false;
        }
        for (k, c) in self.ordered() {
            let name = |f: &str| format!("population.changes[{k}].{f}");
            if c.agent >= n {
                return Err(AimdError::parameter(
                    name("agent"),
                    c.agent,
                    format!("an agent index in 0..{n}"),
                ));
            }
            if c.step == 0 {
                return Err(AimdError::parameter(
                    name("step"),
                    c.step,
                    "a step >= 1 (use absent_at_start for step 0)",
                ));
            }
            let p = &mut present[c.agent];
            match (c.kind, *p) {
                (ChangeKind::Join, true) => {
                    return Err(AimdError::parameter(
                        name("agent"),
                        c.agent,
                        format!("an agent absent at step {} (it is already participating)", c.step),
                    ));
                }
                (ChangeKind::Leave, false) => {
                    return Err(AimdError::parameter(
                        name("agent"),
                        c.agent,
                        format!("an agent present at step {} (it is not participating)", c.step),
                    ));
                }
                (ChangeKind::Join, false) => *p = true,
                (ChangeKind::Leave, true) => *p = false,
            }
        }
        Ok(())
    }

    /// The changes with their original positions, in application order.
    pub(crate) fn ordered(&self) -> Vec<(usize, PopulationChange)> {
        let mut v: Vec<(usize, PopulationChange)> = self.changes.iter().copied().enumerate().collect();
        v.sort_by_key(|&(k, c)| (c.step, k)); // stable: same step keeps the given order
        v
    }

    /// A schedule from changes alone: an agent whose first change (in step order) is a join
    /// is absent from step 0 until it joins.
    ///
    /// ```
    /// # use aimd_core::{ChangeKind, PopulationChange, PopulationSchedule};
    /// let s = PopulationSchedule::from_changes(vec![
    ///     PopulationChange { step: 50, agent: 3, kind: ChangeKind::Join },
    ///     PopulationChange { step: 10, agent: 1, kind: ChangeKind::Leave },
    /// ]);
    /// assert_eq!(s.absent_at_start, vec![3]);
    /// ```
    pub fn from_changes(changes: Vec<PopulationChange>) -> Self {
        let mut s = Self {
            changes,
            ..Self::default()
        };
        let mut seen = std::collections::HashSet::new();
        for (_, c) in s.ordered() {
            if seen.insert(c.agent) && c.kind == ChangeKind::Join {
                s.absent_at_start.push(c.agent);
            }
        }
        s
    }

    /// Convenience: `agents` leave at `step`.
    pub fn leave_at(mut self, step: u64, agents: impl IntoIterator<Item = usize>) -> Self {
        self.changes.extend(agents.into_iter().map(|agent| PopulationChange {
            step,
            agent,
            kind: ChangeKind::Leave,
        }));
        self
    }

    /// Convenience: `agents` are absent at start and join at `step`.
    pub fn join_at(mut self, step: u64, agents: impl IntoIterator<Item = usize>) -> Self {
        for agent in agents {
            self.absent_at_start.push(agent);
            self.changes.push(PopulationChange {
                step,
                agent,
                kind: ChangeKind::Join,
            });
        }
        self
    }
}

/// Agents arriving at random and staying for random lifetimes, drawn into a schedule
/// from a seed (so a run with it is as reproducible as any other).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RandomChurn {
    /// Agents present at step 0 (agents `0..initial`).
    pub initial: usize,
    /// Mean arrivals per step (Poisson), `>= 0`.
    pub arrival_rate: f64,
    /// Mean lifetime in steps (exponential, rounded up to whole steps), `> 0`; also applies
    /// to the initial agents.
    pub mean_lifetime: f64,
    /// Most agents present at once (`<= n`); arrivals beyond it are turned away.
    pub cap: usize,
    /// Seed of the draws.
    #[serde(default)]
    pub seed: u64,
}

impl RandomChurn {
    /// The joins and leaves a random churn draws over `steps` steps, in expectation (rounded
    /// up): arrivals are at most `arrival_rate` per step, and at most `cap` agents present at a
    /// time, each staying `max(1, mean_lifetime)` steps on average, can leave per lifetime.
    pub(crate) fn expected_changes(&self, steps: u64) -> u128 {
        let steps = steps as f64;
        let turnover = self.cap as f64 / self.mean_lifetime.max(1.0);
        let joins = self.arrival_rate.min(turnover) * steps + self.cap as f64;
        let changes = (self.initial as f64 + 2.0 * joins).ceil();
        if changes >= u128::MAX as f64 {
            u128::MAX
        } else {
            changes as u128
        }
    }

    /// Checks the parameters for a pool of `n` agents.
    pub fn validate(&self, n: usize) -> Result<()> {
        if self.cap == 0 || self.cap > n {
            return Err(AimdError::parameter(
                "population.random.cap",
                self.cap,
                format!("an integer in 1..={n} (the agents available)"),
            ));
        }
        if self.initial > self.cap {
            return Err(AimdError::parameter(
                "population.random.initial",
                self.initial,
                format!("an integer in 0..={} (the cap)", self.cap),
            ));
        }
        if !(self.arrival_rate.is_finite() && self.arrival_rate >= 0.0 && self.arrival_rate <= 1e6) {
            return Err(AimdError::parameter(
                "population.random.arrival_rate",
                self.arrival_rate,
                "a number in [0, 1e6]",
            ));
        }
        if !(self.mean_lifetime.is_finite() && self.mean_lifetime > 0.0) {
            return Err(AimdError::parameter(
                "population.random.mean_lifetime",
                self.mean_lifetime,
                "a finite number > 0",
            ));
        }
        Ok(())
    }

    /// The schedule over `steps` steps for a pool of `n` agents. Arrivals take the
    /// lowest-numbered agent that has never been present, then the one gone longest; each
    /// agent present gets a lifetime when it arrives.
    ///
    /// ```
    /// # use aimd_core::RandomChurn;
    /// let churn = RandomChurn { initial: 40, arrival_rate: 0.05, mean_lifetime: 2_000.0, cap: 60, seed: 1 };
    /// let s = churn.schedule(60, 10_000)?;
    /// assert_eq!(s.absent_at_start, (40..60).collect::<Vec<_>>());
    /// assert!(s.validate(60).is_ok());
    /// assert_eq!(churn.schedule(60, 10_000)?, s); // reproducible
    /// # Ok::<(), aimd_core::AimdError>(())
    /// ```
    pub fn schedule(&self, n: usize, steps: u64) -> Result<PopulationSchedule> {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Exp, Poisson};
        self.validate(n)?;
        let changes = self.expected_changes(steps);
        crate::limits::memory::check(
            "population.random",
            format!("about {changes} joins and leaves over {steps} steps"),
            changes.saturating_mul(PER_CHANGE),
        )?;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(self.seed);
        let life =
            Exp::new(1.0 / self.mean_lifetime).map_err(|e| AimdError::input("population.random", e.to_string()))?;
        let arrivals = (self.arrival_rate > 0.0)
            .then(|| Poisson::new(self.arrival_rate))
            .transpose()
            .map_err(|e| AimdError::input("population.random", e.to_string()))?;
        let lifetime = |rng: &mut rand_chacha::ChaCha8Rng| -> u64 { (life.sample(rng).ceil() as u64).max(1) };
        let mut s = PopulationSchedule {
            absent_at_start: (self.initial..n).collect(),
            ..PopulationSchedule::default()
        };
        // (departure step, agent) of everyone present; free agents in arrival-preference order.
        let mut present: std::collections::BTreeSet<(u64, usize)> = std::collections::BTreeSet::new();
        for agent in 0..self.initial {
            present.insert((lifetime(&mut rng), agent));
        }
        let mut fresh: std::collections::VecDeque<usize> = (self.initial..n).collect();
        let mut gone: std::collections::VecDeque<usize> = std::collections::VecDeque::new();
        let Some(arrivals) = arrivals else {
            // Departures only: the same leaves, without a pass over every step.
            while let Some((t, agent)) = present.pop_first().filter(|&(t, _)| t <= steps) {
                s.changes.push(PopulationChange {
                    step: t,
                    agent,
                    kind: ChangeKind::Leave,
                });
            }
            return Ok(s);
        };
        for step in 1..=steps {
            while let Some(&(t, agent)) = present.first() {
                if t > step {
                    break;
                }
                present.pop_first();
                s.changes.push(PopulationChange {
                    step,
                    agent,
                    kind: ChangeKind::Leave,
                });
                gone.push_back(agent);
            }
            let k = arrivals.sample(&mut rng) as u64;
            for _ in 0..k {
                if present.len() >= self.cap {
                    break;
                }
                let Some(agent) = fresh.pop_front().or_else(|| gone.pop_front()) else {
                    break;
                };
                s.changes.push(PopulationChange {
                    step,
                    agent,
                    kind: ChangeKind::Join,
                });
                present.insert((step + lifetime(&mut rng), agent));
            }
        }
        Ok(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn random_churn_respects_cap_and_rates() {
        let churn = RandomChurn {
            initial: 100,
            arrival_rate: 0.5,
            mean_lifetime: 300.0,
            cap: 180,
            seed: 4,
        };
        let n = 400;
        let steps = 40_000;
        let s = churn.schedule(n, steps).unwrap();
        s.validate(n).unwrap();
        let mut present = 100usize;
        let mut peak = 0;
        let mut area = 0u64;
        let mut last = 0;
        for c in &s.changes {
            area += present as u64 * (c.step - last);
            last = c.step;
            match c.kind {
                ChangeKind::Join => present += 1,
                ChangeKind::Leave => present -= 1,
            }
            peak = peak.max(present);
        }
        assert!(peak <= 180);
        // Little's law: mean population = arrival rate x mean lifetime = 150 (below the cap).
        let mean = area as f64 / last as f64;
        assert!((mean / 150.0 - 1.0).abs() < 0.1, "mean population {mean}");
        let joins = s.changes.iter().filter(|c| c.kind == ChangeKind::Join).count() as f64;
        assert!(
            (joins / steps as f64 / 0.5 - 1.0).abs() < 0.1,
            "arrival rate {}",
            joins / steps as f64
        );
        let bad = RandomChurn {
            cap: 500,
            ..churn.clone()
        };
        assert!(
            bad.schedule(n, 10)
                .unwrap_err()
                .to_string()
                .starts_with("population.random.cap = 500")
        );
    }

    #[test]
    fn validation_names_the_change() {
        let s = PopulationSchedule::default().leave_at(10, [3]).leave_at(20, [3]);
        let e = s.validate(5).unwrap_err().to_string();
        assert!(e.starts_with("population.changes[1].agent = 3"), "{e}");
        let s = PopulationSchedule::default().join_at(5, [1]);
        assert!(s.validate(5).is_ok());
        assert!(PopulationSchedule::default().leave_at(0, [1]).validate(5).is_err());
        assert!(
            PopulationSchedule::default()
                .leave_at(3, [9])
                .validate(5)
                .unwrap_err()
                .to_string()
                .contains("0..5")
        );
        let s = PopulationSchedule {
            absent_at_start: vec![2, 2],
            ..PopulationSchedule::default()
        };
        assert!(s.validate(5).is_err());
    }
}
