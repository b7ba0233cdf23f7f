//! The simulation state and one step of it.

use crate::averaging::Averaging;
use crate::channel::{Channel, ExtraDelay, Loss};
use crate::columns::{Columns, ColumnsMut};
use crate::config::{Algorithm, RunConfig};
use crate::control::{ControlUnit, SignalPath};
use crate::cost::{CostModel, Gradient, SeparableCost};
use crate::draws::Draws;
use crate::error::{AimdError, Result};
use crate::kernel::{
    self, CHUNK, ChunkOut, Clock, Column, Everyone, Ewma, Heard, Held, Param, PerAgent, Shared, first_non_finite,
    lane_sum,
};
use crate::population::{ChangeKind, PopulationChange};
use crate::reduce::{Combine, ExactSum, LIMBS, Shard};
use crate::scenario::Scenario;
use crate::window::{self, WindowState};
use rayon::prelude::*;
use std::sync::Arc;

/// Below this many agents a column is processed on the calling thread: rayon's fork/join
/// costs more than the work. The chunking is the same either way, so are the results.
const PARALLEL_MIN_AGENTS: usize = 16 * CHUNK;

/// Runs `f` in the run's own thread pool when it has one (`threads` set), else in rayon's
/// global pool.
fn install<R: Send>(pool: Option<&rayon::ThreadPool>, f: impl FnOnce() -> R + Send) -> R {
    match pool {
        Some(p) => p.install(f),
        None => f(),
    }
}

thread_local! {
    /// Which agents of a chunk heard an event (faulty channel only).
    static EVENTS: std::cell::RefCell<Vec<bool>> = const { std::cell::RefCell::new(Vec::new()) };
    /// Per-thread chunk scratch (scaling factors, uniform draws): allocated on a thread's
    /// first decrease and reused for every chunk after, so steps never allocate and the
    /// scratch stays hot in L1/L2.
    static SCRATCH: std::cell::RefCell<Vec<f64>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// The state of a run and the machinery that advances it.
///
/// State is struct-of-arrays: demands `x` and averages `xbar` are `n x m` column-major
/// arrays (resource `j` at `[j*n .. (j+1)*n]`). One [`step`](Engine::step) is: the
/// [`ControlUnit`] observes the total demand `sum_i x_ij(k)` and transmits its bits into the
/// [`SignalPath`]; the agents act on the bits the path delivers, each using only its own
/// state; every column is updated in one fused pass over fixed chunks of agents.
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
    control: ControlUnit,
    signal: SignalPath,
    acting: Vec<bool>,
    heard: Vec<bool>,
    partials: Vec<ChunkOut>,
    /// The local agents are global agents `offset..offset + n` of `n_global`.
    offset: usize,
    n_global: usize,
    /// Combines the partials with the other shards' (`None`: the engine runs every agent).
    group: Option<Arc<dyn Combine>>,
    /// This step's demand sum of every chunk, `[j * chunks + c]`: the partials the exact
    /// reduction combines into `totals`.
    chunk_sums: Vec<f64>,
    sums: Vec<ExactSum>,
    /// This step's clamped evaluations and lost bits per resource (before combining).
    step_clamped: Vec<u64>,
    step_lost: Vec<u64>,
    /// The integer buffer a sharded step combines.
    reduce_buf: Vec<i64>,
    /// A stop asked for here, and whether any shard has asked (see [`Engine::request_stop`]).
    stop_requested: bool,
    stop_agreed: bool,
    /// Raw scaling factors for costs that are not separable, in blocks of `block` agents,
    /// each block column-major (empty for separable costs).
    lambda_buf: Vec<f64>,
    block: usize,
    draws: Draws,
    pool: Option<Arc<rayon::ThreadPool>>,
    churn: Option<Churn>,
    channel: Option<ChannelState>,
    bits_lost: Vec<u64>,
    averaging: Averaging,
    window: Option<WindowState>,
    failed: bool,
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

/// Who participates and since when, for a run whose population changes.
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
}

/// Everything a chunk needs to update one resource column; shared read-only by all chunks.
struct ColumnJob<'a> {
    /// Global index of the engine's first agent: costs, parameters and draws are keyed by
    /// global agent.
    offset: usize,
    algorithm: Algorithm,
    event: bool,
    j: usize,
    step: u64,
    /// The averages' clock of a fixed population (its reciprocal computed once per step).
    clock: Shared,
    churn: Option<&'a Churn>,
    alpha: f64,
    beta: f64,
    gamma_norm: f64,
    alpha_col: Option<&'a [f64]>,
    beta_col: Option<&'a [f64]>,
    separable: Option<&'a crate::cost::SeparablePolynomial>,
    lambda_col: Option<LambdaColumn<'a>>,
    draws: &'a Draws,
    /// Set when the channel is not perfect: agents may hear different bits.
    channel: Option<ChannelView<'a>>,
    averaging: Averaging,
}

/// What a chunk needs to know of a faulty channel.
#[derive(Clone, Copy)]
struct ChannelView<'a> {
    signal: &'a SignalPath,
    extra: Option<&'a [usize]>,
    loss: &'a Loss,
    bad: &'a [bool],
    draws: &'a Draws,
}

/// Per-agent state of a faulty channel.
#[derive(Debug, Clone)]
struct ChannelState {
    loss: Loss,
    /// Extra delay per agent (empty: none).
    extra: Vec<usize>,
    max_extra: usize,
    /// Gilbert-Elliott link state per agent (`true`: bad).
    bad: Vec<bool>,
    /// Global index of the first agent (the draws are keyed by global agent).
    offset: usize,
    /// Loss and link-state draws, independent of S-AIMD's (stream `m` drives the links).
    draws: Draws,
}

/// Where the precomputed scaling factors of one resource are in `Engine::lambda_buf`.
#[derive(Clone, Copy)]
struct LambdaColumn<'a> {
    buf: &'a [f64],
    n: usize,
    m: usize,
    block: usize,
    j: usize,
}

impl<'a> LambdaColumn<'a> {
    fn chunk(&self, lo: usize, len: usize) -> &'a [f64] {
        let b = lo / self.block;
        let start = b * self.block;
        let rows = self.block.min(self.n - start);
        let at = start * self.m + self.j * rows + (lo - start);
        &self.buf[at..at + len]
    }
}

impl ChannelState {
    /// The channel state of global agents `agents`.
    fn new(channel: &Channel, agents: std::ops::Range<usize>, m: usize, seed: u64) -> Option<Self> {
        if channel.is_ideal() {
            return None;
        }
        // Independent of S-AIMD's draws: a different key.
        let draws = Draws::new(seed ^ 0x6A09_E667_F3BC_C908, m + 1);
        let extra = match &channel.extra_delay {
            ExtraDelay::None => Vec::new(),
            ExtraDelay::PerAgent { steps } => steps[agents.clone()].to_vec(),
            ExtraDelay::Uniform { max } => {
                let mut u = vec![0.0; agents.len()];
                draws.fill_uniform(u64::MAX, m, agents.start, &mut u);
                u.iter()
                    .map(|u| ((u * (*max as f64 + 1.0)) as usize).min(*max))
                    .collect()
            }
        };
        Some(Self {
            loss: channel.loss.clone(),
            max_extra: extra.iter().copied().max().unwrap_or(0),
            extra,
            bad: vec![false; agents.len()],
            offset: agents.start,
            draws,
        })
    }

    /// Moves every Gilbert-Elliott link one step along its Markov chain (stream `m` of the
    /// channel's draws, keyed by step and agent).
    fn advance_links(&mut self, step: u64) {
        let Loss::GilbertElliott {
            good_to_bad,
            bad_to_good,
            ..
        } = self.loss
        else {
            return;
        };
        let m = self.draws.streams() - 1;
        let mut u = [0.0f64; CHUNK];
        for (c, bad) in self.bad.chunks_mut(CHUNK).enumerate() {
            let u = &mut u[..bad.len()];
            self.draws.fill_uniform(step, m, self.offset + c * CHUNK, u);
            for (b, &u) in bad.iter_mut().zip(u.iter()) {
                *b = if *b { u >= bad_to_good } else { u < good_to_bad };
            }
        }
    }
}

impl ColumnJob<'_> {
    fn chunk(&self, c: usize, x: &mut [f64], xbar: &mut [f64]) -> ChunkOut {
        match self.churn {
            None => self.chunk_averaged(c, x, xbar, self.clock),
            Some(ch) => {
                let (lo, len) = (c * CHUNK, x.len());
                let clock = PerAgent {
                    k: self.step as f64,
                    born: &ch.born[lo..lo + len],
                    active: &ch.active[lo..lo + len],
                };
                self.chunk_averaged(c, x, xbar, clock)
            }
        }
    }

    #[inline(always)]
    fn chunk_averaged<C: Clock>(&self, c: usize, x: &mut [f64], xbar: &mut [f64], clock: C) -> ChunkOut {
        match self.averaging {
            Averaging::Full => self.chunk_with(c, x, xbar, clock),
            Averaging::Exponential { weight } => self.chunk_with(c, x, xbar, Ewma { inner: clock, weight }),
            // The window pass sets the averages once the demands have moved.
            Averaging::Window { .. } => self.chunk_with(c, x, xbar, Held { inner: clock }),
        }
    }

    /// The raw scaling factors of the chunk's agents at their current averages: computed into
    /// `buf` for separable costs, read from the precomputed buffer otherwise.
    #[inline(always)]
    fn lambdas<'s>(&'s self, lo: usize, xbar: &[f64], buf: &'s mut [f64]) -> Result<&'s [f64], ChunkOut> {
        let len = buf.len();
        match (self.separable, self.lambda_col) {
            (Some(sep), _) => {
                let g = self.offset + lo;
                // f'(x)/x straight from the polynomial where the powers allow (no division
                // and no special case at x = 0), else the gradient divided by the average.
                let ratio = sep.ratio_column(self.j, g..g + len, xbar, buf);
                if !ratio {
                    sep.partial_column(self.j, g..g + len, xbar, buf);
                }
                if !lane_sum(buf).is_finite() {
                    return Err(ChunkOut {
                        bad: first_non_finite(buf, "gradient"),
                        ..ChunkOut::default()
                    });
                }
                if ratio {
                    kernel::scale(self.gamma_norm, buf);
                } else {
                    kernel::scaling_factors(self.gamma_norm, xbar, buf, |i| sep.piece_ratio_at_zero(g + i, self.j));
                }
                Ok(buf)
            }
            (None, Some(col)) => Ok(col.chunk(lo, len)),
            (None, None) => unreachable!("scaling factors are precomputed for non-separable costs"),
        }
    }

    /// Which agents of a chunk behind a faulty channel hear an event (each agent's extra
    /// delay and losses) into `events`; returns the bits lost. `u` is scratch for the draws.
    fn hear<C: Clock>(&self, lo: usize, clock: C, ch: ChannelView<'_>, events: &mut [bool], u: &mut [f64]) -> u64 {
        for (i, e) in events.iter_mut().enumerate() {
            let extra = ch.extra.map_or(0, |d| d[lo + i]);
            *e = ch.signal.deliver_late(extra)[self.j] && clock.active(i);
        }
        let mut lost = 0;
        if *ch.loss != Loss::None && events.iter().any(|&e| e) {
            ch.draws.fill_uniform(self.step, self.j, self.offset + lo, u);
            for (i, (e, &u)) in events.iter_mut().zip(u.iter()).enumerate() {
                let p = match *ch.loss {
                    Loss::None => 0.0,
                    Loss::Independent { p } => p,
                    Loss::GilbertElliott {
                        loss_good, loss_bad, ..
                    } => {
                        if ch.bad[lo + i] {
                            loss_bad
                        } else {
                            loss_good
                        }
                    }
                };
                if *e && u < p {
                    *e = false;
                    lost += 1;
                }
            }
        }
        lost
    }

    /// The one dispatch of a chunk: who heard an event (nobody, everyone on a perfect
    /// channel, each agent its own bit behind a faulty one), then [`kernel::update`] with
    /// the algorithm's [`Decrease`](kernel::Decrease) rule. Common parameters stay scalars
    /// on a perfect channel so the loops vectorise.
    fn chunk_with<C: Clock>(&self, c: usize, x: &mut [f64], xbar: &mut [f64], clock: C) -> ChunkOut {
        let lo = c * CHUNK;
        let len = x.len();
        SCRATCH.with_borrow_mut(|scratch| {
            if scratch.len() < 2 * CHUNK {
                scratch.resize(2 * CHUNK, 0.0); // once per thread, never again
            }
            let (lambda, u) = scratch.split_at_mut(CHUNK);
            let (lambda, u) = (&mut lambda[..len], &mut u[..len]);
            let Some(ch) = self.channel else {
                return match (self.event, self.alpha_col, self.beta_col) {
                    (false, None, _) => kernel::increase(x, xbar, self.alpha, clock),
                    (false, Some(a), _) => kernel::increase(x, xbar, &a[lo..lo + len], clock),
                    (true, _, None) => self.back_off(lo, x, xbar, Everyone, 0.0, self.beta, clock, lambda, u),
                    (true, _, Some(b)) => self.back_off(lo, x, xbar, Everyone, 0.0, &b[lo..lo + len], clock, lambda, u),
                };
            };
            EVENTS.with_borrow_mut(|events| {
                if events.len() < CHUNK {
                    events.resize(CHUNK, false); // once per thread
                }
                let events = &mut events[..len];
                let lost = self.hear(lo, clock, ch, events, u);
                let alpha = self
                    .alpha_col
                    .map_or(Column::Common(self.alpha), |a| Column::PerAgent(&a[lo..lo + len]));
                let mut out = if events.iter().any(|&e| e) {
                    let beta = self
                        .beta_col
                        .map_or(Column::Common(self.beta), |b| Column::PerAgent(&b[lo..lo + len]));
                    self.back_off(lo, x, xbar, &events[..], alpha, beta, clock, lambda, u)
                } else {
                    kernel::increase(x, xbar, alpha, clock)
                };
                out.lost = lost;
                out
            })
        })
    }

    /// A chunk in which the agents `heard` back off by the algorithm's rule (scaling factors
    /// into `lambda`, S-AIMD's draws into `u`) and the others add `alpha`.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn back_off<H: Heard, A: Param, B: Param, C: Clock>(
        &self,
        lo: usize,
        x: &mut [f64],
        xbar: &mut [f64],
        heard: H,
        alpha: A,
        beta: B,
        clock: C,
        lambda: &mut [f64],
        u: &mut [f64],
    ) -> ChunkOut {
        if self.algorithm == Algorithm::Classic {
            return kernel::update(x, xbar, heard, alpha, kernel::Classic { beta }, clock);
        }
        let lambda = match self.lambdas(lo, xbar, lambda) {
            Ok(l) => l,
            Err(bad) => return bad,
        };
        if self.algorithm == Algorithm::Deterministic {
            kernel::update(x, xbar, heard, alpha, kernel::Deterministic { lambda, beta }, clock)
        } else {
            self.draws.fill_uniform(self.step, self.j, self.offset + lo, u);
            let rule = kernel::Stochastic {
                lambda,
                uniform: u,
                beta,
            };
            kernel::update(x, xbar, heard, alpha, rule, clock)
        }
    }
}

impl Engine {
    /// A fresh run at step 0 (`x(0) = xbar(0) = 0`) of `scenario` under `config`
    /// (validated here, and its state checked against the [`MemoryLimit`](crate::MemoryLimit)
    /// in force; `config.steps` only sets the steps a random churn is drawn over).
    pub fn new(scenario: Arc<Scenario>, config: &RunConfig) -> Result<Self> {
        crate::footprint::check_engine(&scenario, config)?;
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
        if r.start > r.end || r.end > n || (r.start % CHUNK != 0 && r.start != n) {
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
        crate::footprint::check_shard_engine(&scenario, config, r.len())?;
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
        config.validate(&scenario)?;
        let population = config.population.drawn(n_global, config.steps)?;
        let pool = match config.threads {
            Some(t) => Some(Arc::new(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(t)
                    .build()
                    .map_err(|e| AimdError::input("threads", format!("cannot start {t} worker threads: {e}")))?,
            )),
            None => None,
        };
        let cost = scenario.agents().cost();
        let block = match cost {
            CostModel::Custom(_) => n.next_multiple_of(CHUNK),
            _ => CHUNK,
        };
        let lambda_buf = if cost.as_separable().is_some() {
            Vec::new()
        } else {
            vec![0.0; n * m]
        };
        Ok(Self {
            control: ControlUnit::with_policy(scenario.resources(), &config.control),
            signal: SignalPath::with_extra_delay(m, config.delay, config.channel.max_extra_delay()),
            algorithm: config.algorithm,
            n,
            m,
            k: 0,
            demand: vec![0.0; n * m],
            average: vec![0.0; n * m],
            totals: vec![0.0; m],
            clamped: vec![0; m],
            acting: vec![false; m],
            heard: vec![false; m],
            partials: vec![ChunkOut::default(); n.div_ceil(CHUNK)],
            offset,
            n_global,
            group,
            chunk_sums: vec![0.0; m * n.div_ceil(CHUNK)],
            sums: vec![ExactSum::new(); m],
            step_clamped: vec![0; m],
            step_lost: vec![0; m],
            reduce_buf: Vec::new(),
            stop_requested: false,
            stop_agreed: false,
            lambda_buf,
            block,
            draws: Draws::new(config.seed, m),
            pool,
            churn: (!population.is_fixed()).then(|| {
                let mut active = vec![true; n];
                for &a in &population.absent_at_start {
                    if agents.contains(&a) {
                        active[a - offset] = false;
                    }
                }
                Churn {
                    active,
                    born: vec![0.0; n],
                    changes: population.ordered().into_iter().map(|(_, c)| c).collect(),
                    next: 0,
                    version: 0,
                }
            }),
            channel: ChannelState::new(&config.channel, agents.clone(), m, config.seed),
            bits_lost: vec![0; m],
            averaging: config.averaging,
            window: match config.averaging {
                Averaging::Window { steps } => Some(WindowState::new(n, m, steps)),
                _ => None,
            },
            failed: false,
            scenario,
        })
    }

    /// Advances the state from `x(k)` to `x(k+1)`.
    ///
    /// On error (a non-finite value) the engine is left stopped: further steps fail.
    pub fn step(&mut self) -> Result<()> {
        if self.failed {
            return Err(AimdError::input("engine", "a previous step failed; start a new run"));
        }
        let r = self.step_inner();
        self.failed = r.is_err();
        r
    }

    fn step_inner(&mut self) -> Result<()> {
        let local = self.advance();
        self.reduce(local)
    }

    /// The shard-local part of a step: every column moves from `x(k)` to `x(k+1)`, joins
    /// and leaves apply, and `chunk_sums` holds the partial sums of `x(k+1)`.
    fn advance(&mut self) -> Result<()> {
        let bits = self.control.observe(&self.totals);
        self.signal.transmit(bits);
        self.acting.copy_from_slice(self.signal.deliver());
        if let Some(ch) = &mut self.channel {
            ch.advance_links(self.k);
        }
        // Costs that couple resources need their scaling factors before any column moves:
        // for every resource whose events some agent may hear this step (all agents hear
        // `acting` on a perfect channel; late agents hear older bits).
        if !self.lambda_buf.is_empty() && self.algorithm != Algorithm::Classic {
            self.heard.copy_from_slice(&self.acting);
            if let Some(ch) = &self.channel {
                for e in 1..=ch.max_extra {
                    for (h, &b) in self.heard.iter_mut().zip(self.signal.deliver_late(e)) {
                        *h |= b;
                    }
                }
            }
            if self.heard.iter().any(|&b| b) {
                self.precompute_lambda()?;
            }
        }
        for j in 0..self.m {
            self.column_pass(j)?;
            if self.window.is_some() {
                self.window_pass(j);
            }
        }
        self.k += 1;
        self.apply_population_changes();
        Ok(())
    }

    /// Combines the chunk partials of the step into the totals the control unit observes
    /// next: exactly, so the totals do not depend on how agents are split into chunks,
    /// threads or shards. A sharded engine also learns here whether any shard failed.
    fn reduce(&mut self, local: Result<()>) -> Result<()> {
        let (m, chunks) = (self.m, self.partials.len());
        let Some(group) = self.group.clone() else {
            local?;
            for j in 0..m {
                let s = &mut self.sums[j];
                s.clear();
                s.add_all(&self.chunk_sums[j * chunks..(j + 1) * chunks]);
                self.totals[j] = s.value();
                self.clamped[j] += self.step_clamped[j];
                self.bits_lost[j] += self.step_lost[j];
            }
            return Ok(());
        };
        let buf = &mut self.reduce_buf;
        buf.clear();
        for j in 0..m {
            let s = &mut self.sums[j];
            s.clear();
            if local.is_ok() {
                s.add_all(&self.chunk_sums[j * chunks..(j + 1) * chunks]);
            }
            buf.extend_from_slice(s.limbs());
        }
        buf.extend(self.step_clamped.iter().chain(&self.step_lost).map(|&c| c as i64));
        buf.push(i64::from(self.stop_requested));
        buf.push(i64::from(local.is_err()));
        group.sum_i64(buf);
        self.stop_agreed = buf[buf.len() - 2] > 0;
        if buf[buf.len() - 1] > 0 {
            local?;
            return Err(AimdError::input(
                "shard",
                format!("another shard failed at step {}; its error ends the run", self.k),
            ));
        }
        for j in 0..m {
            let limbs: &[i64; LIMBS] = buf[j * LIMBS..(j + 1) * LIMBS].try_into().expect("LIMBS per resource");
            self.totals[j] = ExactSum::from_limbs(limbs).value();
            self.clamped[j] += buf[m * LIMBS + j] as u64;
            self.bits_lost[j] += buf[m * LIMBS + m + j] as u64;
        }
        Ok(())
    }

    fn column_pass(&mut self, j: usize) -> Result<()> {
        let n = self.n;
        let scenario = &*self.scenario;
        let res = &scenario.resources()[j];
        let agents = scenario.agents();
        let (ng, lo) = (self.n_global, self.offset);
        let job = ColumnJob {
            offset: lo,
            algorithm: self.algorithm,
            event: self.acting[j],
            j,
            step: self.k,
            clock: Shared::at_step(self.k),
            churn: self.churn.as_ref(),
            alpha: res.alpha,
            beta: res.beta,
            gamma_norm: res.gamma_norm,
            alpha_col: agents.alpha().map(|a| &a[j * ng + lo..j * ng + lo + n]),
            beta_col: agents.beta().map(|b| &b[j * ng + lo..j * ng + lo + n]),
            separable: agents.cost().as_separable(),
            lambda_col: (!self.lambda_buf.is_empty()).then_some(LambdaColumn {
                buf: &self.lambda_buf,
                n,
                m: self.m,
                block: self.block,
                j,
            }),
            draws: &self.draws,
            channel: self.channel.as_ref().map(|ch| ChannelView {
                signal: &self.signal,
                extra: (!ch.extra.is_empty()).then_some(ch.extra.as_slice()),
                loss: &ch.loss,
                bad: &ch.bad,
                draws: &ch.draws,
            }),
            averaging: self.averaging,
        };
        let x = &mut self.demand[j * n..(j + 1) * n];
        let xbar = &mut self.average[j * n..(j + 1) * n];
        let parts = &mut self.partials;
        if n >= PARALLEL_MIN_AGENTS {
            let work = || {
                x.par_chunks_mut(CHUNK)
                    .zip(xbar.par_chunks_mut(CHUNK))
                    .zip(parts.par_iter_mut())
                    .enumerate()
                    .for_each(|(c, ((x, a), out))| *out = job.chunk(c, x, a));
            };
            install(self.pool.as_deref(), work)
        } else {
            for (c, ((x, a), out)) in x
                .chunks_mut(CHUNK)
                .zip(xbar.chunks_mut(CHUNK))
                .zip(parts.iter_mut())
                .enumerate()
            {
                *out = job.chunk(c, x, a);
            }
        }
        let chunks = self.partials.len();
        let (mut clamped, mut lost) = (0, 0);
        for (c, p) in self.partials.iter().enumerate() {
            if let Some((off, quantity, value)) = p.bad {
                return Err(AimdError::NonFinite {
                    quantity,
                    value,
                    step: self.k + 1,
                    agent: self.offset + c * CHUNK + off,
                    resource: j,
                });
            }
            self.chunk_sums[j * chunks + c] = p.sum_x;
            clamped += p.clamped;
            lost += p.lost;
        }
        self.step_clamped[j] = clamped;
        self.step_lost[j] = lost;
        Ok(())
    }

    /// Sets the sliding-window averages of resource `j` from the demands just computed.
    fn window_pass(&mut self, j: usize) {
        let (n, k) = (self.n, self.k);
        let Some(win) = self.window.as_mut() else { return };
        let w = win.len();
        let slot = ((k + 1) % w as u64) as usize;
        let (hist, back) = win.column(j);
        let x = &self.demand[j * n..(j + 1) * n];
        let xbar = &mut self.average[j * n..(j + 1) * n];
        let (churn, clock) = (self.churn.as_ref(), Shared::at_step(k));
        let one = |c: usize, x: &[f64], xbar: &mut [f64], back: &mut [f64], hist: &mut [f64]| match churn {
            None => window::update(x, xbar, back, hist, w, slot, clock),
            Some(ch) => {
                let lo = c * CHUNK;
                let len = x.len();
                let clock = PerAgent {
                    k: k as f64,
                    born: &ch.born[lo..lo + len],
                    active: &ch.active[lo..lo + len],
                };
                window::update(x, xbar, back, hist, w, slot, clock)
            }
        };
        // A chunk's whole window is one contiguous block of its history.
        let block = CHUNK * w;
        let work = || {
            x.par_chunks(CHUNK)
                .zip(xbar.par_chunks_mut(CHUNK))
                .zip(back.par_chunks_mut(CHUNK))
                .zip(hist.par_chunks_mut(block))
                .enumerate()
                .for_each(|(c, (((x, a), b), h))| one(c, x, a, b, h));
        };
        if n >= PARALLEL_MIN_AGENTS {
            install(self.pool.as_deref(), work)
        } else {
            for (c, (((x, a), b), h)) in x
                .chunks(CHUNK)
                .zip(xbar.chunks_mut(CHUNK))
                .zip(back.chunks_mut(CHUNK))
                .zip(hist.chunks_mut(block))
                .enumerate()
            {
                one(c, x, a, b, h);
            }
        }
    }

    /// Joins and leaves scheduled for the step just reached, so that the state `x(k)` the
    /// control unit observes next (and any record of step `k`) already has them: a leaving
    /// agent's demand is released (the totals drop at once), a joining agent starts from
    /// zero with a fresh average.
    #[inline]
    fn apply_population_changes(&mut self) {
        let (n, k, offset) = (self.n, self.k, self.offset);
        let Some(ch) = self.churn.as_mut() else { return };
        let mut changed = false;
        while let Some(c) = ch.changes.get(ch.next).copied().filter(|c| c.step == k) {
            ch.next += 1;
            // Every shard sees every change (the population version is global) and applies
            // those of its own agents.
            changed = true;
            let Some(i) = c.agent.checked_sub(offset).filter(|&i| i < n) else {
                continue;
            };
            match c.kind {
                ChangeKind::Leave => ch.active[i] = false,
                ChangeKind::Join => {
                    ch.active[i] = true;
                    ch.born[i] = k as f64;
                    for j in 0..self.m {
                        self.average[j * n + i] = 0.0;
                        if let Some(win) = self.window.as_mut() {
                            // A fresh window whose first sample is x(k) = 0.
                            win.restart(i, j, k);
                        }
                    }
                }
            }
            for j in 0..self.m {
                self.demand[j * n + i] = 0.0;
            }
        }
        if changed {
            ch.version += 1;
            // The same chunk sums the kernels produce, for the exact reduction of the step.
            for (s, x) in self
                .chunk_sums
                .iter_mut()
                .zip(self.demand.chunks(n.max(1)).flat_map(|col| col.chunks(CHUNK)))
            {
                *s = lane_sum(x);
            }
        }
    }

    /// Whether each agent participates now (`None`: the population is fixed, all do).
    pub fn active(&self) -> Option<&[bool]> {
        self.churn.as_ref().map(|c| c.active.as_slice())
    }

    /// A counter that changes whenever agents join or leave (0 for a fixed population).
    pub fn population_version(&self) -> u64 {
        self.churn.as_ref().map_or(0, |c| c.version)
    }

    /// Scaling factors for costs whose gradient couples resources: all gradients at
    /// `xbar(k)` must be taken before any column moves on to `k+1`.
    fn precompute_lambda(&mut self) -> Result<()> {
        let (n, m, block, offset) = (self.n, self.m, self.block, self.offset);
        let scenario = &*self.scenario;
        let cost = scenario.agents().cost();
        let avg = Columns::new(&self.average, n);
        let heard = &self.heard;
        let step = self.k;
        let one = |b: usize, buf: &mut [f64]| -> Result<()> {
            let lo = b * block;
            let rows = buf.len() / m;
            let x = avg.block(lo..lo + rows);
            let g = offset + lo;
            cost.gradient_block(g..g + rows, x, ColumnsMut::new(buf, rows))?;
            if let Some(pos) = buf.iter().position(|g| !g.is_finite()) {
                return Err(AimdError::NonFinite {
                    quantity: "gradient",
                    value: buf[pos],
                    step: step + 1,
                    agent: g + pos % rows,
                    resource: pos / rows,
                });
            }
            for (j, r) in scenario.resources().iter().enumerate() {
                if heard[j] {
                    let col = &mut buf[j * rows..(j + 1) * rows];
                    kernel::scaling_factors(r.gamma_norm, x.column(j), col, |i| {
                        cost.gradient_ratio_at_zero(g + i, j, x.block(i..i + 1))
                    });
                }
            }
            Ok(())
        };
        let buf = &mut self.lambda_buf;
        if cost.is_thread_safe() && n >= PARALLEL_MIN_AGENTS {
            let work = || {
                buf.par_chunks_mut(block * m)
                    .enumerate()
                    .try_for_each(|(b, c)| one(b, c))
            };
            install(self.pool.as_deref(), work)
        } else {
            buf.chunks_mut(block * m).enumerate().try_for_each(|(b, c)| one(b, c))
        }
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
        crate::metrics::gradient_matrix(cost, &self.average, self.offset..self.offset + self.n, self.block)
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
        self.stop_requested = true;
        if self.group.is_none() {
            self.stop_agreed = true;
        }
    }

    /// Whether a stop was requested here or, for a shard, by any shard by the last step.
    pub fn stop_agreed(&self) -> bool {
        self.stop_agreed
    }

    /// The global agents this engine runs: all of them, or its shard's.
    pub fn agents(&self) -> std::ops::Range<usize> {
        self.offset..self.offset + self.n
    }

    /// The group combining this shard's partials with the other shards' (`None`: not sharded).
    pub(crate) fn group(&self) -> Option<&dyn Combine> {
        self.group.as_deref()
    }

    pub(crate) fn block_size(&self) -> usize {
        self.block
    }

    pub(crate) fn in_pool<R: Send>(&self, f: impl FnOnce() -> R + Send) -> R {
        install(self.pool.as_deref(), f)
    }
}
