//! Running a whole configuration: steps, records, traces, optimum, interruption.

use crate::engine::Engine;
use crate::error::{AimdError, Result};
use crate::exact::Shard;
use crate::model::config::{OptimumMethod, RunConfig};
use crate::model::scenario::Scenario;
use crate::optimum::{self, Optimum};
use crate::run::metrics::{self, Record, RecordInput};
use crate::run::results::{RunResult, Trace};
use std::ops::ControlFlow;
use std::sync::Arc;
use std::time::Instant;

/// Watches a run between steps: progress reporting, interruption (return `Break` to stop
/// at this step boundary; the result is then marked incomplete).
pub trait Observer {
    /// Called after every step with the step just reached and the steps requested.
    fn on_step(&mut self, step: u64, steps: u64) -> ControlFlow<()> {
        let _ = (step, steps);
        ControlFlow::Continue(())
    }

    /// The steps at which this observer decides to stop: only multiples of this (an
    /// interruption it polls for, such as Ctrl-C, aside). A run with feedback delay
    /// `d >= 2` advances in blocks of up to `d` steps ([`Engine::step_block`]) and calls
    /// [`on_step`](Self::on_step) for each step of a block after the block: blocks end on
    /// these multiples, so a stop decided there comes at the same step as step by step,
    /// while a polled interruption takes effect at the end of its block. The default, 1,
    /// ends a block after every step (no blocking).
    fn decides_every(&self) -> u64 {
        1
    }
}

/// An observer that never interrupts.
impl Observer for () {
    fn decides_every(&self) -> u64 {
        u64::MAX
    }
}

/// A configured run, ready to go; [`simulate`] is the one-call form.
#[derive(Debug, Clone)]
pub struct Simulation {
    scenario: Arc<Scenario>,
    config: RunConfig,
    optimum: Option<Arc<Optimum>>,
    shard: Option<Shard>,
}

impl Simulation {
    /// Validates `config` against `scenario` and checks that the run (its state, optimum,
    /// traces and records) fits the [`MemoryLimit`](crate::MemoryLimit) in force.
    pub fn new(scenario: Arc<Scenario>, config: RunConfig) -> Result<Self> {
        // The memory check first: validation itself allocates per agent.
        crate::engine::footprint::check_run(&scenario, &config)?;
        config.validate(&scenario)?;
        Ok(Self {
            scenario,
            config,
            optimum: None,
            shard: None,
        })
    }

    /// [`Simulation::new`] for one shard of the population: the memory check is of this
    /// shard ([`Engine::new_shard`]'s state for `shard.agents`), plus what every shard keeps
    /// of the whole run (optimum, records), the traces of its own traced agents and, on the
    /// first shard (agents from 0), another shard's final arrays and trace, which a front
    /// end receives there one at a time to write them (see [`with_shard`](Self::with_shard)).
    pub fn new_shard(scenario: Arc<Scenario>, config: RunConfig, shard: Shard) -> Result<Self> {
        crate::engine::footprint::check_shard_run(&scenario, &config, shard.agents.clone())?;
        config.validate(&scenario)?;
        Ok(Self {
            scenario,
            config,
            optimum: None,
            shard: Some(shard),
        })
    }

    /// Runs one shard of the population ([`Engine::new_shard`]): every shard of the run
    /// must run the same simulation, each with its own shard. Records, events and counters
    /// are those of the whole run on every shard; the result's `demand`, `average` and
    /// `gradient` hold the shard's agents only (column-major over them) and its traces
    /// those of the traced agents it owns. An interruption is agreed between the shards
    /// at the next step, so all stop at the same step.
    pub fn with_shard(mut self, shard: Shard) -> Self {
        self.shard = Some(shard);
        self
    }

    /// Uses an optimum computed earlier (several runs over the same agents share one),
    /// instead of solving again when `config.optimum` is set. [`run`](Self::run) refuses
    /// one solved for other costs or capacities (its [`Optimum::fingerprint`]).
    pub fn with_optimum(mut self, optimum: Arc<Optimum>) -> Self {
        self.optimum = Some(optimum);
        self
    }

    /// Carries out the run.
    pub fn run(&self, observer: &mut dyn Observer) -> Result<RunResult> {
        self.run_from(observer, None)
    }

    /// [`run`](Self::run), with the engine of the global agents `remote.0` taking its bits
    /// from the source `remote.1` when given ([`Engine::new_remote`]).
    pub(crate) fn run_from(
        &self,
        observer: &mut dyn Observer,
        remote: Option<(std::ops::Range<usize>, Box<dyn crate::BitSource>)>,
    ) -> Result<RunResult> {
        if let Some(o) = &self.optimum {
            let own = self.shard.as_ref().map(|s| s.agents.len());
            check_belongs(o, &self.scenario, own)?;
        }
        // A random churn is drawn here, over the steps this run carries out.
        let population = self
            .config
            .population
            .drawn(self.scenario.n_agents(), self.config.steps)?
            .into_owned();
        let config = RunConfig {
            population: population.clone(),
            ..self.config.clone()
        };
        let mut engine = match remote {
            None => self.start_engine(&config)?,
            Some((agents, source)) => Engine::new_remote(self.scenario.clone(), &config, agents, source)?,
        };
        let method = self
            .config
            .optimum
            .or(self.optimum.as_ref().map(|_| OptimumMethod::Auto));
        let capacity = Capacities::new(&config, &self.scenario);
        let tracker = match (method, &self.optimum) {
            (None, _) => None,
            // A shared optimum is for the whole population: usable while everyone is present
            // (and, with moving capacities, while they are the scenario's).
            (Some(_), Some(o)) if population.absent_at_start.is_empty() && capacity.at_base(0) => {
                Some(OptimumTracker::new(&engine, Some(o.clone()), capacity.base.clone())?)
            }
            (Some(method), _) => {
                let caps = capacity.at(0);
                let solved = solve_for_active(&engine, &config, method, &*capacity.scenario(&caps)?)?;
                Some(OptimumTracker::new(&engine, solved, caps)?)
            }
        };
        let start = Instant::now();
        let mut recorder = Recorder::new(&config, tracker, method, &engine, capacity);
        recorder.take_traces(&engine)?;
        let complete = step_to_end(&mut engine, &mut recorder, observer)?;
        let k = engine.current_step();
        if recorder.records.last().map(|r| r.step) != Some(k) && k > 0 {
            recorder.record(&engine)?;
        }
        let gradient = engine.in_pool(|| engine.gradient_at_average())?;
        let tracking = crate::run::tracking::tracking(&recorder.records, &config.capacity, &recorder.capacity.base);
        let wall_seconds = start.elapsed().as_secs_f64();
        let (optimum, optimum_cost) = match recorder.tracker {
            // The optimum of the run's last capacities (with moving capacities: x*(K)).
            Some(OptimumTracker {
                optimum: Some(o), cost, ..
            }) => (Some(o), Some(cost)),
            Some(_) | None => (None, None),
        };
        let (events, lambda_clamped, bits_lost) = (
            engine.events().to_vec(),
            engine.lambda_clamped().to_vec(),
            engine.bits_lost().to_vec(),
        );
        // The final state moves into the result: no copy of the n x m arrays.
        let (demand, average) = engine.into_state();
        Ok(RunResult {
            algorithm: self.config.algorithm,
            requested_steps: self.config.steps,
            steps: k,
            complete,
            n_agents: self.scenario.n_agents(),
            resources: self.scenario.resources().iter().map(|r| r.name.clone()).collect(),
            events,
            lambda_clamped,
            bits_lost,
            records: recorder.records,
            traces: recorder.traces,
            demand,
            average,
            gradient,
            optimum,
            optimum_cost,
            wall_seconds,
            population,
            tracking,
        })
    }

    /// The engine of the run (`config`: with its churn drawn), of the whole population or
    /// of this simulation's shard.
    fn start_engine(&self, config: &RunConfig) -> Result<Engine> {
        let Some(shard) = &self.shard else {
            return Engine::new(self.scenario.clone(), config);
        };
        // Every shard learns whether all started: one that failed (its memory limit, a bad
        // range) would otherwise leave the others waiting at the first step.
        let engine = Engine::new_shard(self.scenario.clone(), config, shard.clone());
        let mut failed = [i64::from(engine.is_err())];
        shard.group.sum_i64(&mut failed);
        match engine {
            Err(e) => Err(e),
            Ok(_) if failed[0] > 0 => Err(AimdError::input(
                "shard",
                "another shard could not start the run; its error ends the run",
            )),
            Ok(e) => Ok(e),
        }
    }
}

/// Steps `engine` to the run's end, taking traces and records on the way; returns whether
/// the run completed (`false`: an observer asked to stop, and every shard agreed).
///
/// With delayed feedback the engine advances in blocks ([`Engine::step_block`]) that end
/// at every record step, at the run's last step, at the steps the observer decides on
/// ([`Observer::decides_every`]) and after every step when agents are traced (traces are
/// of every step). The block lengths depend only on the configuration, so every shard of
/// a run takes the same blocks. A stop asked for inside a block comes at its end.
fn step_to_end(engine: &mut Engine, recorder: &mut Recorder<'_>, observer: &mut dyn Observer) -> Result<bool> {
    let (steps, every) = (recorder.config.steps, recorder.config.record_every);
    // Traces are decided on the whole run's list, the same on every shard.
    let traced = !recorder.config.trace.is_empty();
    let decides = observer.decides_every().max(1);
    // The next record step and the next step the observer decides on (multiples of
    // `every` and `decides` past the current step), moved on as they are reached: no
    // division per step.
    let after = |k: u64, period: u64| (k / period).saturating_add(1).saturating_mul(period);
    let k_start = engine.current_step();
    let (mut next_record, mut next_decide) = (after(k_start, every), after(k_start, decides));
    while engine.current_step() < steps {
        let k0 = engine.current_step();
        let span = if traced {
            1
        } else {
            (steps - k0).min(next_record - k0).min(next_decide - k0)
        };
        let done = engine.step_block(span)?;
        if done == 0 {
            return Ok(false); // a remote control unit ended the run (Engine::new_remote)
        }
        let k = k0 + done;
        if traced {
            recorder.take_traces(engine)?;
        }
        if k == next_decide {
            next_decide = next_decide.saturating_add(decides);
        }
        let at_record = k == next_record;
        if at_record {
            next_record = next_record.saturating_add(every);
        }
        if at_record || k == steps {
            recorder.record(engine)?;
        }
        let mut stop = false;
        for s in k0 + 1..=k.min(steps - 1) {
            if observer.on_step(s, steps).is_break() {
                stop = true;
                break;
            }
        }
        if stop {
            engine.request_stop();
        }
        if k < steps && engine.stop_agreed() {
            return Ok(false);
        }
    }
    Ok(true)
}

/// What a run keeps of its steps: the traces of the traced agents this engine owns, and
/// the records with the optimum they are measured against.
struct Recorder<'a> {
    config: &'a RunConfig,
    tracker: Option<OptimumTracker>,
    method: Option<OptimumMethod>,
    capacity: Capacities,
    traces: Vec<Trace>,
    records: Vec<Record>,
    /// One agent's gradient (scratch for the traces).
    grad: Vec<f64>,
}

impl<'a> Recorder<'a> {
    fn new(
        config: &'a RunConfig,
        tracker: Option<OptimumTracker>,
        method: Option<OptimumMethod>,
        engine: &Engine,
        capacity: Capacities,
    ) -> Self {
        let (steps, m, own) = (config.steps, engine.scenario().n_resources(), engine.agents());
        let traces = config
            .trace
            .iter()
            .filter(|a| own.contains(a))
            .map(|&agent| {
                let cap = (steps as usize + 1).saturating_mul(m);
                Trace {
                    agent,
                    demand: Vec::with_capacity(cap),
                    average: Vec::with_capacity(cap),
                    gradient: Vec::with_capacity(cap),
                }
            })
            .collect();
        Self {
            config,
            tracker,
            method,
            capacity,
            traces,
            records: Vec::with_capacity((steps / config.record_every) as usize + 2),
            grad: vec![0.0; m],
        }
    }

    /// Appends the current state of every traced agent.
    fn take_traces(&mut self, engine: &Engine) -> Result<()> {
        let (lo, len) = (engine.agents().start, engine.agents().len());
        let m = self.grad.len();
        for t in &mut self.traces {
            let i = t.agent;
            engine.agent_gradient(i, &mut self.grad)?;
            for j in 0..m {
                t.demand.push(engine.demand()[j * len + i - lo]);
                t.average.push(engine.average()[j * len + i - lo]);
            }
            t.gradient.extend_from_slice(&self.grad);
        }
        Ok(())
    }

    /// Appends the record of the current step.
    fn record(&mut self, engine: &Engine) -> Result<()> {
        let k = engine.current_step();
        let caps = self.capacity.at(k);
        let mut r = record_tracked(
            engine,
            self.config,
            self.tracker.as_mut(),
            self.method,
            &self.capacity,
            &caps,
        )?;
        if self.capacity.moves() {
            r.capacity = caps;
        }
        self.records.push(r);
        Ok(())
    }
}

/// An optimum handed to a run must be the scenario's own: measuring a run against the
/// `x*` of other costs gives plausible-looking, meaningless distances and cost ratios. A
/// shard of `own` agents also takes its own part of `x*` ([`optimum::solve_shard`]).
fn check_belongs(o: &Optimum, scenario: &Scenario, own: Option<usize>) -> Result<()> {
    if o.belongs_to(scenario) || own.is_some_and(|k| o.belongs_to_shard(scenario, k)) {
        return Ok(());
    }
    Err(AimdError::parameter(
        "optimum",
        format!(
            "an optimum of {} demands with fingerprint {:016x}",
            o.x.len(),
            o.fingerprint
        ),
        format!(
            "the optimum of this scenario ({} agents x {} resources, fingerprint {:016x}): it was \
             solved for other costs or capacities",
            scenario.n_agents(),
            scenario.n_resources(),
            optimum::fingerprint(scenario.agents().cost(), &scenario.capacities())
        ),
    ))
}

/// The capacities of a run over its steps, `C_j(k)`, as the records and the optimum see
/// them (the control unit reads the same schedule itself).
struct Capacities {
    schedule: Arc<crate::model::capacity::CapacitySchedule>,
    /// The scenario's `C_j`.
    base: Vec<f64>,
    scenario: Arc<Scenario>,
}

impl Capacities {
    fn new(config: &RunConfig, scenario: &Arc<Scenario>) -> Self {
        Self {
            schedule: config.capacity.clone(),
            base: scenario.capacities(),
            scenario: scenario.clone(),
        }
    }

    /// Whether the capacities move (else every `C_j(k)` is `C_j`).
    fn moves(&self) -> bool {
        !self.schedule.is_constant()
    }

    /// `C_j(k)`.
    fn at(&self, k: u64) -> Vec<f64> {
        let mut c = self.base.clone();
        if self.moves() {
            self.schedule.fill(&self.base, k, &mut c);
        }
        c
    }

    /// Whether the capacities at `k` are the scenario's own (bit for bit).
    fn at_base(&self, k: u64) -> bool {
        !self.moves() || same(&self.at(k), &self.base)
    }

    /// The scenario with capacities `caps`: the problem whose optimum is `x*(k)`.
    fn scenario(&self, caps: &[f64]) -> Result<std::borrow::Cow<'_, Scenario>> {
        if same(caps, &self.base) {
            return Ok(std::borrow::Cow::Borrowed(&self.scenario));
        }
        Ok(std::borrow::Cow::Owned(self.scenario.with_capacities(caps)?))
    }
}

/// Bit-for-bit equality of two capacity vectors (what the optimum cache keys on).
fn same(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

/// The most bytes of earlier optima a run keeps for capacities that come back (a periodic
/// profile's, a step that is undone); past it the cache starts again.
const OPTIMUM_CACHE_BYTES: usize = 64 << 20;

/// The optimum the current participants should approach under the capacities in force,
/// re-solved when either changes: the optima of capacities seen before (under the same
/// participants) are kept, up to [`OPTIMUM_CACHE_BYTES`], and not solved again.
struct OptimumTracker {
    /// `None` while nobody participates: there is no optimum to approach, and the records
    /// of those steps carry no distance.
    optimum: Option<Arc<Optimum>>,
    cost: f64,
    version: u64,
    /// The capacities `optimum` was solved for.
    capacities: Vec<f64>,
    /// Earlier optima of this population, by their capacities' bits.
    cache: std::collections::HashMap<Vec<u64>, (Option<Arc<Optimum>>, f64)>,
}

impl OptimumTracker {
    fn new(engine: &Engine, optimum: Option<Arc<Optimum>>, capacities: Vec<f64>) -> Result<Self> {
        let s = engine.scenario();
        let own = engine.agents();
        let cost = match &optimum {
            // A shard: the cost of its own part of x*, combined exactly with the other
            // shards' (the same blocks as one process, so the same bits).
            Some(o) if engine.group().is_some() => {
                let x = own_part(o, s.n_agents(), own.clone(), s.n_resources());
                let part = engine.in_pool(|| {
                    crate::cost::blocks::social_cost_exact(s.agents().cost(), &x, own.clone(), engine.block_size())
                })?;
                crate::exact::combine_exact(&mut [part], &mut [], engine.group())[0]
            }
            Some(o) => engine.in_pool(|| {
                crate::cost::blocks::social_cost(s.agents().cost(), &o.x, 0..s.n_agents(), engine.block_size())
            })?,
            None => 0.0,
        };
        Ok(Self {
            optimum,
            cost,
            version: engine.population_version(),
            capacities,
            cache: std::collections::HashMap::new(),
        })
    }

    /// Moves to the optimum for `caps` under the current participants: from the cache when
    /// these capacities were seen before, else solved (and the one left kept).
    fn follow(
        &mut self,
        engine: &Engine,
        config: &RunConfig,
        method: OptimumMethod,
        capacity: &Capacities,
        caps: &[f64],
    ) -> Result<()> {
        let key = |c: &[f64]| c.iter().map(|x| x.to_bits()).collect::<Vec<u64>>();
        let population_changed = self.version != engine.population_version();
        if !population_changed && same(caps, &self.capacities) {
            return Ok(());
        }
        let mut cache = std::mem::take(&mut self.cache);
        if population_changed {
            cache.clear();
        } else {
            let entry = (self.optimum.take(), self.cost);
            let bytes = entry.0.as_ref().map_or(0, |o| o.x.len() * 8);
            if (cache.len() + 1) * bytes > OPTIMUM_CACHE_BYTES {
                cache.clear();
            }
            cache.insert(key(&self.capacities), entry);
        }
        match cache.remove(&key(caps)) {
            Some((optimum, cost)) => {
                self.optimum = optimum;
                self.cost = cost;
                self.version = engine.population_version();
                self.capacities = caps.to_vec();
            }
            None => {
                let solved = solve_for_active(engine, config, method, &*capacity.scenario(caps)?)?;
                *self = OptimumTracker::new(engine, solved, caps.to_vec())?;
            }
        }
        self.cache = cache;
        Ok(())
    }
}

/// Who of the global `agents` participates at step `k` under `config`'s schedule (`None`:
/// the population is fixed): the schedule replayed, so a shard knows it for any agents.
fn active_at(config: &RunConfig, agents: std::ops::Range<usize>, k: u64) -> Option<Vec<bool>> {
    let p = &config.population;
    if p.is_fixed() {
        return None;
    }
    let mut active = vec![true; agents.len()];
    for &a in p.absent_at_start.iter().filter(|a| agents.contains(a)) {
        active[a - agents.start] = false;
    }
    for (_, c) in p.ordered().into_iter().take_while(|(_, c)| c.step <= k) {
        if agents.contains(&c.agent) {
            active[c.agent - agents.start] = c.kind == crate::model::population::ChangeKind::Join;
        }
    }
    Some(active)
}

/// The optimum for the agents participating now (0 for absent agents); `None` when nobody
/// participates. A shard solves the separable price search with the other shards
/// ([`optimum::solve_shard_participants`]: its own part of `x*`, the same bits as one
/// process), and every other method whole (an `n x m` matrix, the same bits everywhere).
fn solve_for_active(
    engine: &Engine,
    config: &RunConfig,
    method: OptimumMethod,
    scenario: &Scenario,
) -> Result<Option<Arc<Optimum>>> {
    let n = scenario.n_agents();
    let k = engine.current_step();
    let distributed = matches!(method, OptimumMethod::Auto | OptimumMethod::Separable)
        && scenario.agents().cost().as_separable().is_some();
    let Some(group) = engine.group().filter(|_| distributed) else {
        let solved = match active_at(config, 0..n, k) {
            None => optimum::solve(scenario, method),
            Some(active) if !active.contains(&true) => return Ok(None),
            Some(active) => optimum::solve_participants(scenario, method, &active),
        };
        return solved.map(|o| Some(Arc::new(o)));
    };
    let own = engine.agents();
    let solved = match active_at(config, own.clone(), k) {
        None => optimum::solve_in(scenario, method, own, group),
        Some(active) => {
            // Whether anyone participates, on every shard alike.
            let mut anyone = [i64::from(active.contains(&true))];
            group.sum_i64(&mut anyone);
            if anyone[0] == 0 {
                return Ok(None);
            }
            optimum::participants_in(scenario, method, own, group, &active)
        }
    };
    solved.map(|o| Some(Arc::new(o)))
}

fn record_tracked(
    engine: &Engine,
    config: &RunConfig,
    tracker: Option<&mut OptimumTracker>,
    method: Option<OptimumMethod>,
    capacity: &Capacities,
    caps: &[f64],
) -> Result<Record> {
    let Some(t) = tracker else {
        return record(engine, None, None);
    };
    t.follow(engine, config, method.unwrap_or_default(), capacity, caps)?;
    match &t.optimum {
        Some(o) => record(engine, Some(o), Some(t.cost)),
        None => record(engine, None, None),
    }
}

/// The metrics of the engine's current state.
///
/// `optimum` is the optimum of the whole population (all `n` agents) and `optimum_cost`
/// its social cost. A sharded engine ([`Engine::new_shard`]) must be recorded on every
/// shard at the same step: the shards' partials are combined, and each gets the record of
/// the whole population.
pub fn record(engine: &Engine, optimum: Option<&Optimum>, optimum_cost: Option<f64>) -> Result<Record> {
    let scenario = engine.scenario();
    let (n_all, agents) = (scenario.n_agents(), engine.agents());
    let own = optimum.map(|o| own_part(o, n_all, agents.clone(), scenario.n_resources()));
    let inp = RecordInput {
        cost: scenario.agents().cost(),
        offset: agents.start,
        n: agents.len(),
        m: scenario.n_resources(),
        block: engine.block_size(),
        step: engine.current_step(),
        demand: engine.demand(),
        average: engine.average(),
        optimum: own.as_deref().zip(optimum_cost),
        active: engine.active(),
        group: engine.group(),
    };
    engine.in_pool(|| {
        metrics::record(
            &inp,
            engine.total_demand(),
            engine.events(),
            engine.lambda_clamped(),
            engine.thresholds(),
        )
    })
}

/// The part of `o.x` of the global `agents` of `n_all`, column-major like an engine's state:
/// all of it when it holds only them already (a shard's optimum, `optimum::solve_shard`,
/// or the whole population's when `agents` are all of it), else their rows of each column.
fn own_part(o: &Optimum, n_all: usize, agents: std::ops::Range<usize>, m: usize) -> std::borrow::Cow<'_, [f64]> {
    if agents.len() == n_all || o.x.len() == agents.len() * m {
        o.x.as_slice().into()
    } else {
        o.x.chunks(n_all.max(1))
            .flat_map(|col| &col[agents.clone()])
            .copied()
            .collect::<Vec<f64>>()
            .into()
    }
}

/// Runs `config` on `scenario` to the end.
///
/// ```
/// # use aimd_core::{simulate, Algorithm, RunConfig, Scenario};
/// # use std::sync::Arc;
/// let scenario = Arc::new(Scenario::paper(1)?);
/// let mut config = RunConfig::new(Algorithm::Deterministic, 2_000);
/// config.optimum = None;
/// let result = simulate(&scenario, &config)?;
/// let last = result.last_record().unwrap();
/// assert_eq!(last.step, 2_000);
/// assert!((last.sum_average[0] / 32.0 - 1.0).abs() < 0.1); // RAM averages near capacity
/// # Ok::<(), aimd_core::AimdError>(())
/// ```
pub fn simulate(scenario: &Arc<Scenario>, config: &RunConfig) -> Result<RunResult> {
    Simulation::new(scenario.clone(), config.clone())?.run(&mut ())
}
