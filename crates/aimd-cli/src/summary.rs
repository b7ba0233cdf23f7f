//! What `summary.json` (and the `optimum` of `sweep.json`) holds, as serde writes it:
//! non-finite numbers become `null`.

use aimd_core::{AgentSource, NamedRun, Optimum, OptimumMethod, RunResult, Scenario};
use serde::Serialize;
use std::path::Path;

/// A number for JSON: `None` (written `null`) unless finite.
pub(crate) fn fin(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

fn fins(v: &[f64]) -> Vec<Option<f64>> {
    v.iter().map(|&x| fin(x)).collect()
}

/// The KKT certificate as it appears in `summary.json` (see `aimd_core::optimum::KktReport`).
#[derive(Serialize)]
pub struct KktSummary {
    capacity: Option<f64>,
    negativity: Option<f64>,
    stationarity: Option<f64>,
    dual_feasibility: Option<f64>,
    complementarity: Option<f64>,
    objective_gap: Option<f64>,
    max_violation: Option<f64>,
}

impl KktSummary {
    /// The residuals of `k`.
    pub fn new(k: &aimd_core::optimum::KktReport) -> Self {
        Self {
            capacity: fin(k.capacity),
            negativity: fin(k.negativity),
            stationarity: fin(k.stationarity),
            dual_feasibility: fin(k.dual_feasibility),
            complementarity: fin(k.complementarity),
            objective_gap: fin(k.objective_gap),
            max_violation: fin(k.max_violation()),
        }
    }
}

/// The optimum as it appears in `summary.json`: `status` (`optimal` or `inaccurate`),
/// `success` and the certificate `kkt` say how far its `x*` can be trusted.
#[derive(Serialize)]
pub struct OptimumSummary {
    status: &'static str,
    success: bool,
    objective: Option<f64>,
    cost: Option<f64>,
    method: &'static str,
    prices: Vec<Option<f64>>,
    kkt: KktSummary,
    iterations: u64,
    seconds: Option<f64>,
    warning: Option<String>,
}

impl OptimumSummary {
    /// `optimum_cost`: `sum_i f_i(x*_i)` by the engine's cost code, when known.
    pub fn new(o: &Optimum, optimum_cost: Option<f64>) -> Self {
        Self {
            status: o.status.name(),
            success: o.success(),
            objective: fin(o.objective),
            cost: optimum_cost.and_then(fin),
            method: o.method.name(),
            prices: fins(&o.prices),
            kkt: KktSummary::new(&o.kkt),
            iterations: o.iterations,
            seconds: fin(o.seconds),
            warning: o.warning.clone(),
        }
    }
}

/// The predicted events (`aimd_core::predict_events`) as they appear in `summary.json`,
/// beside the counted ones.
#[derive(Serialize)]
pub struct PredictionSummary {
    law: &'static str,
    rate: Vec<Option<f64>>,
    events: Vec<Option<f64>>,
    bits_per_step: Option<f64>,
    caveats: Vec<String>,
}

impl PredictionSummary {
    /// The prediction of `config` over `steps` steps, or `None` when it needs prices that
    /// the run did not compute (D-/S-AIMD without an optimum).
    pub fn new(
        scenario: &Scenario,
        config: &aimd_core::RunConfig,
        steps: u64,
        optimum: Option<&Optimum>,
    ) -> Option<Self> {
        let mut c = config.clone();
        c.steps = steps.max(1);
        Self::of(aimd_core::predict_events(scenario, &c, optimum).ok()?)
    }

    /// [`PredictionSummary::new`] from the optimum's prices and the totals over all agents of
    /// [`aimd_core::caveat_counts`] (a sharded run, whose ranks each hold a part of `x*`).
    pub fn counted(
        scenario: &Scenario,
        config: &aimd_core::RunConfig,
        steps: u64,
        optimum: Option<(&[f64], &[[u64; 2]])>,
    ) -> Option<Self> {
        let mut c = config.clone();
        c.steps = steps.max(1);
        Self::of(aimd_core::predict_events_counted(scenario, &c, optimum).ok()?)
    }

    fn of(p: aimd_core::EventPrediction) -> Option<Self> {
        Some(Self {
            law: p.law.name(),
            rate: fins(&p.rate),
            events: fins(&p.events),
            bits_per_step: fin(p.bits_per_step),
            caveats: p.caveats,
        })
    }
}

#[derive(Serialize)]
struct ConfigSummary {
    seed: u64,
    delay: usize,
    record_every: u64,
    trace: Vec<usize>,
    threads: Option<usize>,
    optimum: Option<String>,
    control: aimd_core::ControlPolicy,
    channel: aimd_core::Channel,
    averaging: aimd_core::Averaging,
    /// Number of scheduled joins and leaves.
    population_changes: usize,
    /// Agents absent at step 0.
    absent_at_start: usize,
}

#[derive(Serialize)]
#[serde(rename_all = "lowercase")]
enum SourceSummary {
    Tourist { count: usize, seed: u64 },
    Csv(String),
}

/// How the run followed its moving capacities (absent when they are constant).
#[derive(Serialize)]
struct CapacitySummary {
    /// `C_j(K)`: the capacities in force at the last step.
    last: Vec<Option<f64>>,
    band: Option<f64>,
    mean_distance: Option<f64>,
    changes: Vec<ChangeSummary>,
}

#[derive(Serialize)]
struct ChangeSummary {
    start: u64,
    end: u64,
    settle_steps: Option<u64>,
    overshoot: Vec<Option<f64>>,
    overshoot_steps: Vec<Option<u64>>,
}

impl CapacitySummary {
    fn new(r: &RunResult) -> Option<Self> {
        let t = r.tracking.as_ref()?;
        Some(Self {
            last: fins(r.last_record().map_or(&[][..], |l| &l.capacity)),
            band: fin(t.band),
            mean_distance: t.mean_distance.and_then(fin),
            changes: t
                .changes
                .iter()
                .map(|c| ChangeSummary {
                    start: c.start,
                    end: c.end,
                    settle_steps: c.settle_steps,
                    overshoot: fins(&c.overshoot),
                    overshoot_steps: c.overshoot_steps.clone(),
                })
                .collect(),
        })
    }
}

#[derive(Serialize)]
struct FinalSummary {
    step: Option<u64>,
    mean_rel_distance: Option<Vec<Option<f64>>>,
    max_abs_distance: Option<Vec<Option<f64>>>,
    cost_ratio: Option<f64>,
    derivative_spread: Option<Vec<Option<f64>>>,
    sum_average: Option<Vec<Option<f64>>>,
    total_demand: Option<Vec<Option<f64>>>,
    cost_average: Option<f64>,
}

/// `summary.json`, in file order.
#[derive(Serialize)]
pub struct Summary {
    run: String,
    algorithm: &'static str,
    steps: u64,
    requested_steps: u64,
    complete: bool,
    agents: usize,
    resources: Vec<String>,
    capacities: Vec<Option<f64>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    capacity: Option<CapacitySummary>,
    events: Vec<u64>,
    predicted_events: Option<PredictionSummary>,
    lambda_clamped: Vec<u64>,
    bits_lost: Vec<u64>,
    wall_seconds: Option<f64>,
    optimum: Option<OptimumSummary>,
    #[serde(rename = "final")]
    last: FinalSummary,
    config: ConfigSummary,
    agent_source: SourceSummary,
    scenario: String,
    aimd_version: &'static str,
}

impl Summary {
    /// Gathers the summary of run `run` with result `r`; `caveats`: the totals over all
    /// agents of [`aimd_core::caveat_counts`] when `r`'s optimum holds only a shard's part
    /// of `x*` (`None`: counted from it).
    pub fn new(
        scenario_path: &Path,
        source: &AgentSource,
        scenario: &Scenario,
        run: &NamedRun,
        r: &RunResult,
        caveats: Option<&[[u64; 2]]>,
    ) -> Self {
        let last = r.last_record();
        let distance = last.and_then(|l| l.distance.as_ref());
        let c = &run.config;
        Self {
            run: run.name.clone(),
            algorithm: r.algorithm.name(),
            steps: r.steps,
            requested_steps: r.requested_steps,
            complete: r.complete,
            agents: r.n_agents,
            resources: r.resources.clone(),
            capacities: fins(&scenario.capacities()),
            capacity: CapacitySummary::new(r),
            events: r.events.clone(),
            predicted_events: match caveats {
                None => PredictionSummary::new(scenario, c, r.steps, r.optimum.as_deref()),
                Some(counts) => {
                    let prices = r.optimum.as_ref().map(|o| o.prices.as_slice());
                    PredictionSummary::counted(scenario, c, r.steps, prices.map(|p| (p, counts)))
                }
            },
            lambda_clamped: r.lambda_clamped.clone(),
            bits_lost: r.bits_lost.clone(),
            wall_seconds: fin(r.wall_seconds),
            optimum: r.optimum.as_ref().map(|o| OptimumSummary::new(o, r.optimum_cost)),
            last: FinalSummary {
                step: last.map(|l| l.step),
                mean_rel_distance: distance.map(|d| fins(&d.mean_rel)),
                max_abs_distance: distance.map(|d| fins(&d.max_abs)),
                cost_ratio: distance.and_then(|d| fin(d.cost_ratio)),
                derivative_spread: last.map(|l| l.gradient.iter().map(|g| fin(g.spread)).collect()),
                sum_average: last.map(|l| fins(&l.sum_average)),
                total_demand: last.map(|l| fins(&l.total_demand)),
                cost_average: last.and_then(|l| fin(l.cost_average)),
            },
            config: ConfigSummary {
                seed: c.seed,
                delay: c.delay,
                record_every: c.record_every,
                trace: c.trace.clone(),
                threads: c.threads,
                optimum: c.optimum.map(method_name),
                control: c.control.clone(),
                channel: c.channel.clone(),
                averaging: c.averaging,
                // As carried out: a random churn as drawn over this run's steps.
                population_changes: r.population.changes.len(),
                absent_at_start: r.population.absent_at_start.len(),
            },
            agent_source: match source {
                AgentSource::Tourist { count, seed } => SourceSummary::Tourist {
                    count: *count,
                    seed: *seed,
                },
                AgentSource::Csv(path) => SourceSummary::Csv(path.display().to_string()),
            },
            scenario: scenario_path.display().to_string(),
            aimd_version: env!("CARGO_PKG_VERSION"),
        }
    }
}

/// `auto`, `clarabel`, `separable` or `dual`.
pub fn method_name(m: OptimumMethod) -> String {
    m.name().to_string()
}
