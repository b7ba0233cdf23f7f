//! The population's state in the engine ([`Churn`]): who participates and since when, for a
//! run whose population changes; the schedule of joins and leaves is a setting
//! ([`PopulationSchedule`](crate::PopulationSchedule), model/population.rs).

use crate::engine::kernel::AgentClocks;
use crate::model::population::{ChangeKind, PopulationChange, PopulationSchedule};

/// Who participates and since when, for the engine's agents of a run whose population
/// changes; the engine applies the schedule's changes at step boundaries through it.
#[derive(Debug, Clone)]
pub(crate) struct Churn {
    /// Whether each agent participates now.
    pub active: Vec<bool>,
    /// Step at which each agent (last) joined, as f64 (exact below 2^53).
    pub born: Vec<f64>,
    /// Changes in application order; `next` is the first not yet applied.
    changes: Vec<PopulationChange>,
    next: usize,
    /// Bumped whenever the population changes, so metrics know when to re-solve.
    pub version: u64,
    /// The local agents that joined at the last [`apply`](Self::apply), in order (its
    /// capacity kept from step to step, so applying allocates only when more agents join at
    /// once than ever before).
    joined: Vec<usize>,
}

impl Churn {
    /// The state of global agents `agents` at step 0 under `schedule` (already drawn);
    /// `None` for a fixed population, which the engine's fixed path handles at no cost.
    pub fn new(schedule: &PopulationSchedule, agents: std::ops::Range<usize>) -> Option<Self> {
        if schedule.is_fixed() {
            return None;
        }
        let mut active = vec![true; agents.len()];
        for &a in &schedule.absent_at_start {
            if agents.contains(&a) {
                active[a - agents.start] = false;
            }
        }
        Some(Self {
            active,
            born: vec![0.0; agents.len()],
            changes: schedule.ordered().into_iter().map(|(_, c)| c).collect(),
            next: 0,
            version: 0,
            joined: Vec::new(),
        })
    }

    /// The clock of the chunk of local agents `lo..lo + len` at step `k`: each agent's
    /// average runs over its own life, absent agents hold still.
    #[inline(always)]
    pub fn clock(&self, k: u64, lo: usize, len: usize) -> AgentClocks<'_> {
        AgentClocks {
            k: k as f64,
            born: &self.born[lo..lo + len],
            active: &self.active[lo..lo + len],
        }
    }

    /// Applies the joins and leaves scheduled for step `k` (just reached) to the `n x m`
    /// column-major `demand` and `average` of the engine's agents (global `offset..offset +
    /// n`), so that the state `x(k)` the control unit observes next (and any record of step
    /// `k`) already has them: a leaving agent's demand is released (the totals drop at once),
    /// a joining agent starts from zero with a fresh average (its sliding window, if any,
    /// restarts too: [`joined`](Self::joined) names them). Returns whether the population
    /// changed.
    pub fn apply(&mut self, k: u64, offset: usize, demand: &mut [f64], average: &mut [f64]) -> bool {
        let n = self.active.len();
        let m = demand.len().checked_div(n).unwrap_or(0);
        let mut changed = false;
        self.joined.clear();
        while let Some(c) = self.changes.get(self.next).copied().filter(|c| c.step == k) {
            self.next += 1;
            // Every shard sees every change (the population version is global) and applies
            // those of its own agents.
            changed = true;
            let Some(i) = c.agent.checked_sub(offset).filter(|&i| i < n) else {
                continue;
            };
            match c.kind {
                ChangeKind::Leave => self.active[i] = false,
                ChangeKind::Join => {
                    self.active[i] = true;
                    self.born[i] = k as f64;
                    self.joined.push(i);
                    for j in 0..m {
                        average[j * n + i] = 0.0;
                    }
                }
            }
            for j in 0..m {
                demand[j * n + i] = 0.0;
            }
        }
        if changed {
            self.version += 1;
        }
        changed
    }

    /// The local agents that joined at the last [`apply`](Self::apply).
    pub fn joined(&self) -> &[usize] {
        &self.joined
    }
}
