//! An engine whose bits come from a control unit elsewhere ([`crate::engine::exchange`]).

use super::Engine;
use crate::engine::exchange::{BitSource, Exchange};
use crate::error::{AimdError, Result};
use crate::model::config::RunConfig;
use crate::model::scenario::Scenario;
use std::ops::{ControlFlow, Range};
use std::sync::Arc;

/// The bit source of a remote engine and what it last gave.
pub(super) struct Remote {
    /// In a mutex only so that the engine stays `Sync` (its threads share it read-only);
    /// the engine reaches it through `&mut` (`get_mut`), which takes no lock.
    source: std::sync::Mutex<Box<dyn BitSource>>,
    /// The bits of the current step, as the source gave them.
    pub(super) bits: Vec<bool>,
    /// The source ended the run (nothing moved at that step).
    pub(super) stopped: bool,
}

impl Remote {
    /// Asks the source for the bits of step `step`; `false` when it ended the run.
    pub(super) fn exchange(
        &mut self,
        step: u64,
        agents: Range<usize>,
        demand: &[f64],
        active: Option<&[bool]>,
    ) -> Result<bool> {
        let now = Exchange {
            step,
            agents,
            demand,
            active,
        };
        self.bits.fill(false);
        let source = self.source.get_mut().unwrap_or_else(std::sync::PoisonError::into_inner);
        match source.bits(&now, &mut self.bits)? {
            ControlFlow::Continue(()) => Ok(true),
            ControlFlow::Break(()) => {
                self.stopped = true;
                Ok(false)
            }
        }
    }
}

impl Engine {
    /// A fresh run of the global agents `agents` of `scenario` (any range of them, holding
    /// their costs) whose bits come from `source` at every step instead of the engine's own
    /// control unit: the agents' side of a control unit that runs elsewhere
    /// ([`BitSource`]). Everything else is as in [`Engine::new`]: the same update, delay
    /// line, channel, population and averages, keyed by global agent, so with the bits the
    /// whole run's control unit sends, these agents move exactly as in the whole run.
    ///
    /// The engine's own control unit still observes the totals of these agents (what
    /// [`events`](Engine::events) and [`thresholds`](Engine::thresholds) report): those of
    /// the whole run when `agents` are all of them and the source gives the bits of a
    /// control unit observing them. Steps are taken one at a time (no blocking).
    pub fn new_remote(
        scenario: Arc<Scenario>,
        config: &RunConfig,
        agents: Range<usize>,
        source: Box<dyn BitSource>,
    ) -> Result<Self> {
        let n = scenario.n_agents();
        if agents.start >= agents.end || agents.end > n {
            return Err(AimdError::input(
                "agents",
                format!(
                    "{}..{} is not a non-empty range of the {n} agents",
                    agents.start, agents.end
                ),
            ));
        }
        crate::engine::footprint::check_shard_engine(&scenario, config, agents.len())?;
        let mut engine = Self::build(scenario, config, agents, None)?;
        engine.block = 1;
        engine.block_bits = Vec::new();
        engine.remote = Some(Remote {
            source: std::sync::Mutex::new(source),
            bits: vec![false; engine.m],
            stopped: false,
        });
        Ok(engine)
    }

    /// Whether the engine's [`BitSource`] ended the run (see [`Engine::new_remote`]).
    pub fn remote_stopped(&self) -> bool {
        self.remote.as_ref().is_some_and(|r| r.stopped)
    }
}
