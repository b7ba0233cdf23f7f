//! `aimd.simulate`: one whole run with the GIL released, interruptible by Ctrl-C, and its
//! result as numpy arrays.

use crate::args;
use crate::config::{ConfigArgs, find_run};
use crate::errors::{Failure, PyRes, guard};
use crate::optimum::optimum_arg;
use crate::progress::RunObserver;
use crate::result::{PySimulationResult, convert};
use crate::scenario::PyScenario;
use aimd_core::{OptimumMethod, Simulation};
use pyo3::prelude::*;

/// Runs AIMD on ``scenario`` to the end and returns a ``SimulationResult``.
///
/// The GIL is released while the engine runs; Ctrl-C stops it between steps and raises
/// ``KeyboardInterrupt`` (also with ``progress=`` or ``callback=``). Arguments left out take the named ``run``'s value when ``run`` is
/// given, otherwise the defaults below.
///
/// Args:
///     scenario: the ``aimd.Scenario``.
///     algorithm: ``"deterministic"`` (D-AIMD, default), ``"stochastic"`` (S-AIMD) or ``"classic"``.
///     steps: number of steps ``K >= 1`` (default 10000).
///     seed: seed of S-AIMD's draws (default 0).
///     delay: feedback delay ``d >= 0`` (default 1, the paper's timing).
///     record_every: record the metrics every this many steps and at the last step
///         (default ``max(1, steps // 1000)``).
///     trace: agents whose every step is kept (default none).
///     threads: worker threads (default ``None``: all cores).
///     optimum: ``True`` (``"auto"``; the default, except for custom costs, whose optimum
///         (the dual method) calls the Python cost tens to hundreds of times, so they default to
///         ``False``), ``False``, ``"auto"``, ``"clarabel"``, ``"separable"``, ``"dual"``, or an
///         ``aimd.Optimum`` computed earlier for this scenario.
///     run: the name of one of ``scenario.runs`` (or an ``aimd.Run``) to start from.
///     population: agents that come and go, as ``(step, agent, "join" | "leave")`` tuples;
///         an agent whose first change is a join is absent from step 0 until it joins. A
///         leaving agent's demand is released at once and it drops out of every metric; a
///         joining agent starts from zero and averages over its own life; the distance
///         metrics use the optimum of the agents participating at each recorded step.
///         Example: ``population=[(15_000, i, "leave") for i in range(0, 60, 4)]``. Or
///         random churn drawn from its own seed: ``population={"random": {"initial": 40,
///         "arrival_rate": 0.05, "mean_lifetime": 2000.0, "cap": 60, "seed": 1}}`` (Poisson
///         arrivals, exponential lifetimes, at most ``cap`` present).
///     control: how the control unit sets its thresholds: ``None`` or ``"fixed"`` (the
///         resources' ``gamma_j``, the paper), or the integral controller that holds the
///         long-run average total demand at capacity, ``{"policy": "integral", "gain": 0.01,
///         "min_threshold": 0.5, "max_threshold": 2.0}`` (bounds optional, defaults shown):
///         each step ``gamma_j -= gain * (total_j - C_j) / C_j``, clamped into the bounds,
///         still one bit per resource per step. See ``docs/python.md``.
///     channel: a lossy, late channel, as a dict like the TOML key: ``{"loss": {"model":
///         "independent", "p": 0.1}}`` (each bit on its own), ``{"loss": {"model": "per_step",
///         "p": 0.1}}`` (all of an agent's bits of a step together), ``{"loss": {"model":
///         "gilbert_elliott", "good_to_bad": 0.05, "bad_to_good": 0.2, "loss_good": 0.01,
///         "loss_bad": 0.5}}``, ``{"extra_delay": {"model": "uniform", "max": 3}}`` or
///         ``{"extra_delay": {"model": "per_agent", "steps": [...]}}`` (both keys optional; default: a perfect channel). Only event bits
///         can be missed; ``result.bits_lost`` counts them.
///     averaging: the agents' running average: ``"full"`` (default, the paper's),
///         ``{"kind": "window", "steps": W}`` or ``{"kind": "exponential", "weight": w}``.
///     capacity: capacities that move with the step (default: the scenario's, constant),
///         the keys of the scenario file's ``capacity`` table: ``{"change": [{"step": k,
///         "scale": 0.7}]}`` (or ``"value": [...]``, one per resource), ``"ramp": [{"from":
///         a, "to": b, "scale": ...}]``, ``"periodic": {"period": P, "amplitude": a,
///         "phase": 0}``, ``"trace": "file.csv"`` (header ``step,<resource>,...``, relative to
///         the current directory) and ``"band"`` (default 0.05, see ``result.tracking``).
///         The control unit compares ``x(k)`` with ``C_j(k)``; the distances are to the
///         optimum for ``C(k)``; ``timeseries`` gains ``capacity``, ``demand_ratio`` and
///         ``average_ratio``.
///     progress: ``True`` shows a progress bar (tqdm when it is installed, else a plain
///         ``aimd: step k/K (p%)`` line on stderr, at most once a second). Default off.
///     callback: ``f(step, steps)``, called every ``callback_every`` steps (default
///         ``max(1, steps // 100)``) with the step just reached. Returning ``False`` stops
///         the run there (the result has ``complete=False``); an exception it raises stops
///         the run and propagates.
///     callback_every: the callback's interval in steps, ``>= 1``.
///     max_memory: the memory the run may take, in bytes or as a size such as ``"512M"`` or
///         ``"8G"`` (K, M, G, T: powers of 1024); default ``None``: the memory available on
///         the machine. The run's state, traces and records are estimated before anything
///         is allocated; a run that would not fit raises ``ScenarioError`` naming the key
///         (``trace``, ``record_every``, ``agents``, ...), the bytes needed and the limit.
///
/// Raises:
///     ScenarioError: a bad argument (the message names it), or a run that would not fit
///         ``max_memory``.
///     NumericalError: a value became NaN or infinite.
///     SolverError: the reference optimum failed.
///     CustomCostError: a Python cost function failed.
///
/// Example:
///     >>> s = aimd.Scenario.paper(seed=1)
///     >>> d = aimd.simulate(s, "deterministic", steps=5000)
///     >>> st = aimd.simulate(s, "stochastic", steps=5000, optimum=d.reference)
///     >>> dist = lambda r: r.timeseries["mean_rel_distance"][-3:].sum()  # last step, 3 resources
///     >>> bool(dist(d) < dist(st))  # D-AIMD is closer to x* than S-AIMD
///     True
#[pyfunction]
#[pyo3(signature = (scenario, algorithm = None, *, steps = None, seed = None, delay = None,
    record_every = None, trace = None, threads = None, optimum = None, run = None, population = None, control = None, channel = None, averaging = None, capacity = None,
    progress = None, callback = None, callback_every = None, max_memory = None))]
#[allow(clippy::too_many_arguments)]
pub fn simulate(
    py: Python<'_>,
    scenario: &Bound<'_, PyAny>,
    algorithm: Option<Bound<'_, PyAny>>,
    steps: Option<Bound<'_, PyAny>>,
    seed: Option<Bound<'_, PyAny>>,
    delay: Option<Bound<'_, PyAny>>,
    record_every: Option<Bound<'_, PyAny>>,
    trace: Option<Bound<'_, PyAny>>,
    threads: Option<Bound<'_, PyAny>>,
    optimum: Option<Bound<'_, PyAny>>,
    run: Option<Bound<'_, PyAny>>,
    population: Option<Bound<'_, PyAny>>,
    control: Option<Bound<'_, PyAny>>,
    channel: Option<Bound<'_, PyAny>>,
    averaging: Option<Bound<'_, PyAny>>,
    capacity: Option<Bound<'_, PyAny>>,
    progress: Option<Bound<'_, PyAny>>,
    callback: Option<Bound<'_, PyAny>>,
    callback_every: Option<Bound<'_, PyAny>>,
    max_memory: Option<Bound<'_, PyAny>>,
) -> PyRes<PySimulationResult> {
    let scenario = args::instance::<PyScenario>(py, scenario, "scenario", "aimd.Scenario")?.get();
    let limit = args::max_memory(py, max_memory.as_ref())?;
    let n = scenario.inner.n_agents();
    let m = scenario.inner.n_resources();
    let base = match &run {
        None => None,
        Some(r) if r.is_none() => None,
        Some(r) => Some(find_run(py, scenario, r)?.config),
    };
    let from_run = base.is_some();
    let args = ConfigArgs {
        algorithm: algorithm.as_ref(),
        steps: steps.as_ref(),
        seed: seed.as_ref(),
        delay: delay.as_ref(),
        record_every: record_every.as_ref(),
        trace: trace.as_ref(),
        threads: threads.as_ref(),
        population: population.as_ref(),
        control: control.as_ref(),
        channel: channel.as_ref(),
        averaging: averaging.as_ref(),
        capacity: capacity.as_ref(),
    };
    let mut config = args.build(py, base, &scenario.inner, false)?;
    // A named run keeps its own optimum setting; for custom costs (whose optimum calls the
    // Python cost tens to hundreds of times) it is off unless asked for.
    let default = (!from_run).then(|| scenario.custom.is_none().then_some(OptimumMethod::Auto));
    let given = optimum_arg(py, optimum.as_ref(), n, m)?.apply(&mut config.optimum, default);
    let steps_to_run = config.steps;
    let mut sim = args::with_limit(limit, || Simulation::new(scenario.inner.clone(), config))?;
    if let Some(p) = &given {
        sim = sim.with_optimum(p.get().inner.clone());
    }
    let mut observer = RunObserver::new(
        py,
        progress.as_ref(),
        callback.as_ref(),
        callback_every.as_ref(),
        steps_to_run,
    )?;
    let result = py.detach(|| {
        guard(|| {
            let r = args::with_limit(limit, || sim.run(&mut observer));
            if let Some(e) = observer.take_err() {
                return Err(Failure::Python(e));
            }
            r.map_err(Failure::from)
        })
    });
    let reached = result.as_ref().map_or(0, |r| r.steps);
    observer.finish(py, reached, steps_to_run);
    match result {
        Ok(r) => Ok(convert(py, scenario, r, given)?),
        Err(f) => Err(f.into_py(py, scenario.pending()).into()),
    }
}
