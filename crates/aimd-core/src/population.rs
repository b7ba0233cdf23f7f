//! Agents that come and go: a schedule of joins and leaves applied at step boundaries.
//!
//! A leaving agent's demand is released at once (its `x` becomes 0 before the control unit
//! observes the step) and it stops updating; its last average is kept for reporting but it
//! no longer counts in any metric. A joining agent starts at zero, and its running average
//! is over its own life: joined at step `s`, `xbar_i(k) = (1/(k-s+1)) sum_{l=s..k} x_i(l)`.

use crate::error::{AimdError, Result};
use serde::{Deserialize, Serialize};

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

/// Who participates when: agents absent at step 0 and the scheduled changes.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct PopulationSchedule {
    /// Agents not participating at step 0 (they may join later).
    #[serde(default)]
    pub absent_at_start: Vec<usize>,
    /// Joins and leaves, in any order (applied in step order, then in the order given).
    #[serde(default)]
    pub changes: Vec<PopulationChange>,
}

impl PopulationSchedule {
    /// Whether the population is fixed (no absent agents, no changes): the engine then takes
    /// its fixed-population path, which costs nothing extra.
    pub fn is_fixed(&self) -> bool {
        self.absent_at_start.is_empty() && self.changes.is_empty()
    }

    /// Checks indices and consistency (no join of a present agent, no leave of an absent
    /// one) for `n` agents.
    pub fn validate(&self, n: usize) -> Result<()> {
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

#[cfg(test)]
mod tests {
    use super::*;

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
            changes: vec![],
        };
        assert!(s.validate(5).is_err());
    }
}
