//! The simulation state and one step of it: the engine composes the stages of a step,
//! each of which owns its state in its own module (docs/architecture.md).

use crate::columns::{Columns, ColumnsMut};
use crate::control::{ControlUnit, SignalPath};
use crate::cost::{CostModel, Gradient};
use crate::engine::channel::ChannelState;
use crate::engine::chunk::{ColumnJob, RunJob};
use crate::engine::churn::Churn;
use crate::engine::draws::Draws;
use crate::engine::kernel::{CHUNK, ChunkOut, SharedClock};
use crate::engine::lambda::Lambdas;
use crate::engine::reduction::{MAX_BLOCK_STEPS, StepReduction};
use crate::engine::window::WindowState;
use crate::engine::workers::Workers;
use crate::error::{AimdError, Result};
use crate::exact::{Combine, Shard};
use crate::model::averaging::Averaging;
use crate::model::config::{Algorithm, RunConfig};
use crate::model::scenario::Scenario;
use rayon::prelude::*;
use std::sync::Arc;

pub(crate) mod channel;
pub(crate) mod chunk;
pub(crate) mod churn;
pub(crate) mod draws;
pub(crate) mod exchange;
pub(crate) mod footprint;
pub(crate) mod kernel;
pub(crate) mod lambda;
pub(crate) mod reduction;
mod remote;
pub(crate) mod window;
pub(crate) mod workers;

/// The run's inputs every column of a step shares ([`RunJob`]), borrowed from the engine
/// field by field so that its demands, averages and partials stay free to move.
macro_rules! run_job {
    ($e:ident) => {
        RunJob {
            offset: $e.offset,
            n: $e.n,
            n_global: $e.n_global,
            algorithm: $e.algorithm,
            resources: $e.scenario.resources(),
            alpha: $e.scenario.agents().alpha(),
            beta: $e.scenario.agents().beta(),
            separable: $e.scenario.agents().cost().as_separable(),
            lambdas: &$e.lambdas,
            draws: &$e.draws,
            churn: $e.churn.as_ref(),
            channel: $e.channel.as_ref().map(|ch| ch.view(&$e.signal)),
            averaging: $e.averaging,
        }
    };
}

/// The state of a run and the machinery that advances it.
///
/// State is struct-of-arrays: demands `x` and averages `xbar` are `n x m` column-major
/// arrays (resource `j` at `[j*n .. (j+1)*n]`). One [`step`](Engine::step) is a pipeline of
/// stages, each owning its state in its own module (`docs/architecture.md`): the
/// [`ControlUnit`] observes the total demand `sum_i x_ij(k)` and transmits its bits into the
/// [`SignalPath`]; the channel advances its links; the scaling factors of a coupled cost are
/// taken; every column is updated in one fused pass over fixed chunks of agents (the
/// agents act on the bits the path delivers, each using only its own state), then its
/// sliding windows; joins and leaves apply; and the chunks' partial sums are combined
/// exactly into the totals the control unit observes next.
///
/// ```
/// # use aimd_core::{Algorithm, Engine, RunConfig, Scenario};
/// # use std::sync::Arc;
/// let scenario = Arc::new(Scenario::paper(1)?);
/// let mut engine = Engine::new(scenario, &RunConfig::new(Algorithm::Deterministic, 100))?;
/// engine.step()?;
/// assert_eq!(engine.current_step(), 1);
/// assert_eq!(engine.demand()[0], 0.025); // one additive increase of alpha_RAM
/// # Ok::<(), aimd_core::AimdError>(())
/// ```
pub struct Engine {
    scenario: Arc<Scenario>,
    algorithm: Algorithm,
    n: usize,
    m: usize,
    k: u64,
    demand: Vec<f64>,
    average: Vec<f64>,
    totals: Vec<f64>,
    clamped: Vec<u64>,
    bits_lost: Vec<u64>,
    /// The control unit and the bits on their way to the agents.
    control: ControlUnit,
    signal: SignalPath,
    /// The bits the agents act on this step.
    acting: Vec<bool>,
    /// The local agents are global agents `offset..offset + n` of `n_global`.
    offset: usize,
    n_global: usize,
    /// The stages' own state.
    reduction: StepReduction,
    lambdas: Lambdas,
    draws: Draws,
    workers: Workers,
    churn: Option<Churn>,
    channel: Option<ChannelState>,
    averaging: Averaging,
    window: Option<WindowState>,
    failed: bool,
    /// Most steps a [`step_block`](Engine::step_block) advances at once (1: no blocking).
    block: usize,
    /// The bits of the steps of the block being advanced, `[i * m + j]`.
    block_bits: Vec<bool>,
    /// Every column is one chunk and no pass runs between columns: a step moves all
    /// columns in one call ([`RunJob::one_chunk_step`]).
    one_chunk: bool,
    /// The bits come from a control unit elsewhere ([`Engine::new_remote`]).
    remote: Option<remote::Remote>,
}

impl std::fmt::Debug for Engine {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Engine")
            .field("algorithm", &self.algorithm)
            .field("n", &self.n)
            .field("m", &self.m)
            .field("step", &self.k)
            .finish_non_exhaustive()
    }
}

impl Engine {
    /// A fresh run at step 0 (`x(0) = xbar(0) = 0`) of `scenario` under `config`
    /// (validated here, and its state checked against the [`MemoryLimit`](crate::MemoryLimit)
    /// in force; `config.steps` only sets the steps a random churn is drawn over).
    pub fn new(scenario: Arc<Scenario>, config: &RunConfig) -> Result<Self> {
        crate::engine::footprint::check_engine(&scenario, config)?;
        let n = scenario.n_agents();
        Self::build(scenario, config, 0..n, None)
    }

    /// A fresh run of one shard of `scenario`: the global agents `shard.agents` only, their
    /// partial sums combined with the other shards' through `shard.group` at every step.
    /// Every shard of a run must be built from the same scenario and configuration, and
    /// all must step together (each [`step`](Engine::step) waits for the others); the
    /// control unit then sees the same totals on every shard, and the shards together
    /// compute exactly the demands, averages, events and records of the whole run.
    ///
    /// The shard starts on a chunk boundary ([`CHUNK_AGENTS`](crate::CHUNK_AGENTS)); its
    /// arrays ([`demand`](Engine::demand), ...) hold its own agents only, and it is checked
    /// against the [`MemoryLimit`](crate::MemoryLimit) in force for those agents. Costs with
    /// a user-supplied gradient cannot be sharded.
    pub fn new_shard(scenario: Arc<Scenario>, config: &RunConfig, shard: Shard) -> Result<Self> {
        let n = scenario.n_agents();
        let r = shard.agents.clone();
        if r.start > r.end || r.end > n || (!r.start.is_multiple_of(CHUNK) && r.start != n) {
            return Err(AimdError::input(
                "shard.agents",
                format!(
                    "{}..{} is not a range of the {n} agents starting on a multiple of {CHUNK}",
                    r.start, r.end
                ),
            ));
        }
        if matches!(scenario.agents().cost(), CostModel::Custom(_)) {
            return Err(AimdError::input(
                "shard",
                "a cost with a user-supplied gradient cannot be sharded; run it in one process",
            ));
        }
        crate::engine::footprint::check_shard_engine(&scenario, config, r.len())?;
        Self::build(scenario, config, r, Some(shard.group))
    }

    fn build(
        scenario: Arc<Scenario>,
        config: &RunConfig,
        agents: std::ops::Range<usize>,
        group: Option<Arc<dyn Combine>>,
    ) -> Result<Self> {
        let (n_global, m) = (scenario.n_agents(), scenario.n_resources());
        let (offset, n) = (agents.start, agents.len());
        scenario.agents().cost().check_holds(&agents)?;
        config.validate(&scenario)?;
        let population = config.population.drawn(n_global, config.steps)?;
        let mut engine = Self {
            control: ControlUnit::with_policy(scenario.resources(), &config.control)
                .with_capacity(config.capacity.clone()),
            signal: SignalPath::with_extra_delay(m, config.delay, config.channel.max_extra_delay()),
            algorithm: config.algorithm,
            n,
            m,
            k: 0,
            demand: vec![0.0; n * m],
            average: vec![0.0; n * m],
            totals: vec![0.0; m],
            clamped: vec![0; m],
            bits_lost: vec![0; m],
            acting: vec![false; m],
            offset,
            n_global,
            reduction: StepReduction::new(n, m, group),
            lambdas: Lambdas::new(scenario.agents().cost(), n, m),
            draws: Draws::new(config.seed, m),
            workers: Workers::new(config.threads)?,
            churn: Churn::new(&population, agents.clone()),
            channel: ChannelState::new(&config.channel, agents, m, config.seed),
            averaging: config.averaging,
            window: match config.averaging {
                Averaging::Window { steps } => Some(WindowState::new(n, m, steps)),
                _ => None,
            },
            failed: false,
            block: 1,
            block_bits: Vec::new(),
            one_chunk: n > 0 && n <= CHUNK && !matches!(config.averaging, Averaging::Window { .. }),
            remote: None,
            scenario,
        };
        engine.block = engine.blocking(config.delay);
        if engine.block > 1 {
            engine.block_bits = vec![false; engine.block * m];
            engine.reduction.reserve_block(engine.block);
        }
        Ok(engine)
    }

    /// How many steps one pass over the state may advance (temporal blocking, see
    /// [`step_block`](Engine::step_block)): up to `min(delay, MAX_BLOCK_STEPS)` when every
    /// stage of a step but the chunk update is either absent or runs on the totals only,
    /// else 1 (every step on its own, as [`step`](Engine::step)). The cases that keep 1:
    /// - `delay <= 1`: the bit of the next step is not known before this one's totals.
    /// - a channel that is not perfect: its links advance for all agents at every step and
    ///   late agents hear bits older than the path's; a lossy channel's draws are per step.
    /// - a changing population: joins and leaves apply between steps, over all agents.
    /// - window averaging: the window pass runs over the whole column after each step.
    /// - a cost that couples resources (D-AIMD, S-AIMD): its scaling factors are taken over
    ///   all agents and resources before any column moves.
    ///
    /// The control unit (fixed or integral thresholds) only ever sees the totals, and the
    /// bit it sends at step `k` acts at step `k + delay`: it is causal with delay `d` by
    /// construction, so it never ends a block.
    fn blocking(&self, delay: usize) -> usize {
        let coupled = self.lambdas.precomputed() && self.algorithm != Algorithm::Classic;
        let simple = self.channel.is_none() && self.churn.is_none() && self.window.is_none() && !coupled;
        if delay >= 2 && simple {
            delay.min(MAX_BLOCK_STEPS)
        } else {
            1
        }
    }

    /// The most steps one [`step_block`](Engine::step_block) advances (1: this run is
    /// advanced one step at a time).
    pub fn block_steps(&self) -> u64 {
        self.block as u64
    }

    /// Advances up to `max_steps` steps (at most [`block_steps`](Engine::block_steps)) in
    /// one pass over the state and returns how many: with feedback delay `d >= 2` the bits
    /// of the next `d` steps were sent before this step, so each chunk of agents moves
    /// through all the block's steps while it is in cache, keeping each step's partial
    /// sums; then the control unit observes, the signal path carries and the reduction
    /// combines the steps in order. The numbers are the bits [`step`](Engine::step) gives
    /// step by step: each chunk runs the same operations on the same values, and each
    /// step's partials are combined exactly as there (a shard combines all the block's steps
    /// with the other shards in one [`Combine`] call). Where blocking does not apply (see
    /// [`block_steps`](Engine::block_steps)) this is one [`step`](Engine::step).
    ///
    /// A failed step (a non-finite value) is reported as [`step`](Engine::step) reports it,
    /// at the same step, and the engine is stopped there (its step, events and totals are
    /// those of that step); its demands and averages are then partly advanced past the
    /// failed step, as a failed [`step`](Engine::step) leaves them partly advanced to it.
    pub fn step_block(&mut self, max_steps: u64) -> Result<u64> {
        let b = (self.block as u64).min(max_steps) as usize;
        if b <= 1 || self.failed {
            if max_steps == 0 {
                return Ok(0);
            }
            self.step()?;
            return Ok(u64::from(!self.remote_stopped()));
        }
        let m = self.m;
        // The bits acting at steps k..k+b-1 were sent at k-d..k+b-1-d < k.
        for i in 0..b {
            self.block_bits[i * m..(i + 1) * m].copy_from_slice(self.signal.ahead(i));
        }
        for j in 0..m {
            self.column_block(j, b);
        }
        // A shard sends every step's partials and flags to the other shards in one sum for
        // the block (the first local failure and the steps after it flagged as failed).
        let sharded = self.reduction.group().is_some();
        let mut failure = None;
        if sharded {
            for i in 0..b {
                let next = self.k + 1 + i as u64;
                if failure.is_none()
                    && let Err(e) = (0..m).try_for_each(|j| self.reduction.collect_block(j, i, next, self.offset))
                {
                    failure = Some((i, e));
                }
                self.reduction.stage(i, failure.is_none());
            }
            self.reduction.combine_staged(b);
        }
        for i in 0..b {
            let bits = self.control.observe(&self.totals);
            self.signal.transmit(bits);
            self.acting.copy_from_slice(self.signal.deliver());
            debug_assert_eq!(self.acting, self.block_bits[i * m..(i + 1) * m]);
            let next = self.k + 1;
            let local = if sharded {
                match failure.take() {
                    Some((f, e)) if f == i => Err(e),
                    other => {
                        failure = other;
                        Ok(())
                    }
                }
            } else {
                (0..m).try_for_each(|j| self.reduction.collect_block(j, i, next, self.offset))
            };
            if local.is_ok() {
                self.k = next;
            }
            let (totals, clamped, lost) = (&mut self.totals, &mut self.clamped, &mut self.bits_lost);
            let r = if sharded {
                self.reduction.finish_staged(i, local, self.k, totals, clamped, lost)
            } else {
                self.reduction.combine(local, self.k, totals, clamped, lost)
            };
            if r.is_err() {
                self.failed = true;
                return r.map(|()| 0);
            }
        }
        Ok(b as u64)
    }

    /// Resource `j`'s column through the `b` steps of a block, chunk by chunk (each chunk
    /// through all of them before the next), every step's partials into the reduction.
    fn column_block(&mut self, j: usize, b: usize) {
        let (n, m, k, block) = (self.n, self.m, self.k, self.block);
        let bits = &self.block_bits;
        let run = run_job!(self);
        let jobs: [ColumnJob<'_>; MAX_BLOCK_STEPS] = std::array::from_fn(|i| {
            let i = i.min(b - 1);
            let step = k + i as u64;
            ColumnJob {
                run: &run,
                j,
                event: bits[i * m + j],
                step,
                clock: SharedClock::at_step(step),
            }
        });
        let jobs = &jobs[..b];
        // A chunk that fails at a step stops there: that step's error is the block's first
        // (the reduction takes the steps in order), so its later partials are never read.
        let one = |c: usize, x: &mut [f64], a: &mut [f64], out: &mut [ChunkOut]| {
            for (job, o) in jobs.iter().zip(out) {
                *o = job.chunk(c, x, a);
                if o.bad.is_some() {
                    break;
                }
            }
        };
        let x = &mut self.demand[j * n..(j + 1) * n];
        let xbar = &mut self.average[j * n..(j + 1) * n];
        let parts = self.reduction.block_partials_mut(j);
        if Workers::parallel(n) {
            self.workers.install(|| {
                x.par_chunks_mut(CHUNK)
                    .zip(xbar.par_chunks_mut(CHUNK))
                    .zip(parts.par_chunks_mut(block))
                    .enumerate()
                    .for_each(|(c, ((x, a), out))| one(c, x, a, out));
            });
        } else {
            for (c, ((x, a), out)) in x
                .chunks_mut(CHUNK)
                .zip(xbar.chunks_mut(CHUNK))
                .zip(parts.chunks_mut(block))
                .enumerate()
            {
                one(c, x, a, out);
            }
        }
    }

    /// Advances the state from `x(k)` to `x(k+1)`.
    ///
    /// On error (a non-finite value) the engine is left stopped: further steps fail.
    pub fn step(&mut self) -> Result<()> {
        if self.failed {
            return Err(AimdError::input("engine", "a previous step failed; start a new run"));
        }
        let local = self.advance();
        if self.remote_stopped() {
            return local; // the source ended the run: nothing moved
        }
        let r = self
            .reduction
            .combine(local, self.k, &mut self.totals, &mut self.clamped, &mut self.bits_lost);
        self.failed = r.is_err();
        r
    }

    /// The shard-local part of a step: every column moves from `x(k)` to `x(k+1)`, joins
    /// and leaves apply, and the reduction holds the partial sums of `x(k+1)`.
    fn advance(&mut self) -> Result<()> {
        if let Some(r) = self.remote.as_mut() {
            let agents = self.offset..self.offset + self.n;
            let active = self.churn.as_ref().map(|c| c.active.as_slice());
            if !r.exchange(self.k, agents, &self.demand, active)? {
                return Ok(());
            }
            self.control.observe(&self.totals);
            self.signal.transmit(&r.bits);
        } else {
            let bits = self.control.observe(&self.totals);
            self.signal.transmit(bits);
        }
        self.acting.copy_from_slice(self.signal.deliver());
        if let Some(ch) = &mut self.channel {
            ch.advance_links(self.k);
        }
        // Costs that couple resources need their scaling factors before any column moves.
        if self.lambdas.precomputed()
            && self.algorithm != Algorithm::Classic
            && self.lambdas.hear(&self.acting, self.channel.as_ref(), &self.signal)
        {
            self.lambdas
                .precompute(&self.scenario, &self.average, self.offset, self.k, &self.workers)?;
        }
        // The averages' clock of a fixed population: its reciprocal once per step.
        let clock = SharedClock::at_step(self.k);
        let (n, k) = (self.n, self.k);
        let run = run_job!(self);
        if self.one_chunk {
            let out = self.reduction.columns_mut();
            run.one_chunk_step(k, clock, &self.acting, &mut self.demand, &mut self.average, out);
            self.reduction.collect_columns(k + 1, self.offset)?;
        } else {
            // Resource `j`'s column of every chunk, the chunks' partial sums to the
            // reduction, then the column's sliding windows.
            for j in 0..self.m {
                let job = ColumnJob {
                    run: &run,
                    j,
                    event: self.acting[j],
                    step: k,
                    clock,
                };
                let (x, xbar) = (
                    &mut self.demand[j * n..(j + 1) * n],
                    &mut self.average[j * n..(j + 1) * n],
                );
                job.run(x, xbar, self.reduction.partials_mut(), &self.workers);
                self.reduction.collect(j, k + 1, self.offset)?;
                if let Some(win) = self.window.as_mut() {
                    win.pass(j, k, x, xbar, self.churn.as_ref(), &self.workers);
                }
            }
        }
        self.k += 1;
        if let Some(ch) = self.churn.as_mut() {
            let changed = ch.apply(self.k, self.offset, &mut self.demand, &mut self.average);
            if let Some(win) = self.window.as_mut() {
                // A joining agent's fresh window, whose first sample is x(k) = 0.
                for &i in ch.joined() {
                    for j in 0..self.m {
                        win.restart(i, j, self.k);
                    }
                }
            }
            if changed {
                self.reduction.resum(&self.demand, self.n);
            }
        }
        Ok(())
    }

    /// Whether each agent participates now (`None`: the population is fixed, all do).
    pub fn active(&self) -> Option<&[bool]> {
        self.churn.as_ref().map(|c| c.active.as_slice())
    }

    /// A counter that changes whenever agents join or leave (0 for a fixed population).
    pub fn population_version(&self) -> u64 {
        self.churn.as_ref().map_or(0, |c| c.version)
    }

    /// The current step `k` (the state is `x(k)`).
    pub fn current_step(&self) -> u64 {
        self.k
    }

    /// The scenario being simulated.
    pub fn scenario(&self) -> &Arc<Scenario> {
        &self.scenario
    }

    /// The algorithm.
    pub fn algorithm(&self) -> Algorithm {
        self.algorithm
    }

    /// Current demands `x(k)`, column-major `n x m` (a shard: its own agents only).
    pub fn demand(&self) -> &[f64] {
        &self.demand
    }

    /// Current running averages `xbar(k)`, column-major `n x m` (a shard: its own agents only).
    pub fn average(&self) -> &[f64] {
        &self.average
    }

    /// Ends the run and hands over its demands and averages (`x(k)`, `xbar(k)`) without
    /// copying them: a finished run's results need no second copy of the state.
    pub fn into_state(self) -> (Vec<f64>, Vec<f64>) {
        (self.demand, self.average)
    }

    /// Total demand per resource, `sum_i x_ij(k)`.
    pub fn total_demand(&self) -> &[f64] {
        &self.totals
    }

    /// Capacity events (one-bits) the control unit has sent so far, per resource.
    pub fn events(&self) -> &[u64] {
        self.control.bits_sent()
    }

    /// The control unit's current threshold factors `gamma_j` per resource: fixed, or as
    /// moved by the integral controller ([`ControlPolicy::Integral`](crate::ControlPolicy)).
    pub fn thresholds(&self) -> &[f64] {
        self.control.thresholds()
    }

    /// Event bits the agents missed so far (lossy channel), per resource: agent-steps at
    /// which a sent 1-bit did not arrive.
    pub fn bits_lost(&self) -> &[u64] {
        &self.bits_lost
    }

    /// Clamped `lambda` evaluations so far, per resource.
    pub fn lambda_clamped(&self) -> &[u64] {
        &self.clamped
    }

    /// The bits the agents acted on in the last step.
    pub fn last_bits(&self) -> &[bool] {
        &self.acting
    }

    /// Gradients at the current averages, `grad_j f_i(xbar_i(k))`, column-major `n x m`.
    pub fn gradient_at_average(&self) -> Result<Vec<f64>> {
        let cost = self.scenario.agents().cost();
        crate::cost::blocks::gradient_matrix(cost, &self.average, self.agents(), self.lambdas.block())
    }

    /// Gradient of (global) agent `i` at its current average, into `out` (`m` values).
    pub fn agent_gradient(&self, i: usize, out: &mut [f64]) -> Result<()> {
        let Some(local) = i.checked_sub(self.offset).filter(|&l| l < self.n) else {
            return Err(AimdError::input(
                "agent",
                format!("{i} is not one of this engine's agents {:?}", self.agents()),
            ));
        };
        let x = Columns::new(&self.average, self.n).block(local..local + 1);
        self.scenario
            .agents()
            .cost()
            .gradient_block(i..i + 1, x, ColumnsMut::new(out, 1))
    }

    /// Asks to stop the run (an interruption): a shard passes the request to the others
    /// with its next step, after which [`stop_agreed`](Engine::stop_agreed) is true on
    /// every shard; an engine that is not sharded agrees at once.
    pub fn request_stop(&mut self) {
        self.reduction.request_stop();
    }

    /// Whether a stop was requested here or, for a shard, by any shard by the last step.
    pub fn stop_agreed(&self) -> bool {
        self.reduction.stop_agreed() || self.remote_stopped()
    }

    /// The global agents this engine runs: all of them, or its shard's.
    pub fn agents(&self) -> std::ops::Range<usize> {
        self.offset..self.offset + self.n
    }

    /// The group combining this shard's partials with the other shards' (`None`: not sharded).
    pub(crate) fn group(&self) -> Option<&dyn Combine> {
        self.reduction.group()
    }

    /// Agents per block of gradient evaluations (the metrics evaluate costs in the same blocks).
    pub(crate) fn block_size(&self) -> usize {
        self.lambdas.block()
    }

    /// Runs `f` on the run's threads.
    pub(crate) fn in_pool<R: Send>(&self, f: impl FnOnce() -> R + Send) -> R {
        self.workers.install(f)
    }
}
