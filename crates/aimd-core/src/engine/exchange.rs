//! Running the engine against a control unit in another process (the live service of the
//! `aimd-live` crate): the agents' side takes each step's bits from a [`BitSource`] instead
//! of the engine's own [`ControlUnit`](crate::ControlUnit), and the control unit's side adds
//! the demands the agents report with [`total_demand`], the sum the engine itself forms.
//!
//! Nothing here changes the AIMD update: an engine built with
//! [`Engine::new_remote`](crate::Engine::new_remote) runs the same stages, kernels, signal
//! path, channel, population and averages as any other; only where the bits of a step come
//! from differs. With a source that hands over exactly the bits the control unit computes
//! from [`total_demand`] of the agents' demands, the run is bit for bit the simulated one.

use crate::error::Result;
use crate::exact::{CHUNK_AGENTS, ExactSum};
use std::ops::{ControlFlow, Range};

/// What an engine shows its [`BitSource`] at the start of a step: the state `x(k)` its
/// agents report before the control unit's bits of step `k` are known.
#[derive(Debug, Clone)]
pub struct Exchange<'a> {
    /// The step `k` (the state is `x(k)`; the bits asked for are those of step `k`).
    pub step: u64,
    /// The global agents this engine runs.
    pub agents: Range<usize>,
    /// Their demands `x(k)`, column-major `agents.len() x m`.
    pub demand: &'a [f64],
    /// Whether each of them participates now (`None`: a fixed population, all do).
    pub active: Option<&'a [bool]>,
}

/// Where an engine's agents get the control unit's bits of each step from, when the control
/// unit runs elsewhere: a network service, a recording, a test.
///
/// [`bits`](Self::bits) is called once at the start of every step, before anything moves;
/// it reports the agents' state if it needs to, waits for the bits of that step and writes
/// them (`m` values) into `bits`. `Break` ends the run at this step with nothing changed
/// (the result is then marked incomplete); an error stops the run as a failed step does.
///
/// ```
/// use aimd_core::{Algorithm, BitSource, Engine, Exchange, RunConfig, Scenario};
/// use std::ops::ControlFlow;
/// use std::sync::Arc;
///
/// /// Sends an event on every resource at every step.
/// struct Always;
/// impl BitSource for Always {
///     fn bits(&mut self, _now: &Exchange<'_>, bits: &mut [bool]) -> aimd_core::Result<ControlFlow<()>> {
///         bits.fill(true);
///         Ok(ControlFlow::Continue(()))
///     }
/// }
///
/// let scenario = Arc::new(Scenario::paper(1)?);
/// let config = RunConfig::new(Algorithm::Classic, 10);
/// let mut engine = Engine::new_remote(scenario, &config, 40..45, Box::new(Always))?;
/// engine.step()?; // x(1) = alpha: the delay (1) holds the first bit back
/// engine.step()?; // x(2) = beta * x(1)
/// assert_eq!(engine.demand()[0], 0.025 * 0.7);
/// # Ok::<(), aimd_core::AimdError>(())
/// ```
pub trait BitSource: Send {
    /// The control unit's bits of step `now.step` into `bits` (one per resource), or
    /// `Break` when the control unit ended the run at this step.
    fn bits(&mut self, now: &Exchange<'_>, bits: &mut [bool]) -> Result<ControlFlow<()>>;
}

/// The total the engine forms of one resource's demands `x_1j .. x_nj` (every agent of the
/// run in index order, 0 for an agent that does not participate): the lane sum of each chunk
/// of [`CHUNK_AGENTS`] agents, the chunks added exactly ([`ExactSum`]) and rounded once. A
/// control unit that adds the demands its agents report with this function observes the
/// totals of the simulated run bit for bit.
///
/// ```
/// # use aimd_core::total_demand;
/// assert_eq!(total_demand(&[0.5, 0.25, 0.125]), 0.875);
/// assert_eq!(total_demand(&[]), 0.0);
/// ```
pub fn total_demand(column: &[f64]) -> f64 {
    let mut sum = ExactSum::new();
    for chunk in column.chunks(CHUNK_AGENTS) {
        sum.add(crate::engine::kernel::lane_sum(chunk));
    }
    sum.value()
}

impl crate::Simulation {
    /// [`run`](crate::Simulation::run) for the global agents `agents` only, their bits taken
    /// from `source` at every step ([`Engine::new_remote`](crate::Engine::new_remote)):
    /// the records, traces and final state of those agents, measured against the whole
    /// population's optimum. With all agents and the bits of a control unit observing them,
    /// the result is the simulated run's, bit for bit; a source that ends the run gives a
    /// result marked incomplete at that step.
    pub fn run_remote(
        &self,
        observer: &mut dyn crate::Observer,
        agents: Range<usize>,
        source: Box<dyn BitSource>,
    ) -> Result<crate::RunResult> {
        self.run_from(observer, Some((agents, source)))
    }
}
