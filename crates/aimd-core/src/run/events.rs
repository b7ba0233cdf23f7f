//! How many one-bits the control unit will send: the event-rate law (`docs/events.md`).
//!
//! **D-AIMD and S-AIMD: a balance at the optimum.** Over a long run the demands stay bounded,
//! so for every agent the increases balance the decreases:
//! `(1 - r_j) alpha_j = r_j * E[decrease per event]`, where `r_j` is the fraction of steps with
//! an event on resource `j` (shared by all agents: the bit is broadcast). With averages near
//! `x*`, `lambda_ij ~ Gamma_j mu_j / x*_ij`, and the expected decrease per event is
//! `lambda_ij (1 - beta_j) x_ij ~ (1 - beta_j) Gamma_j mu_j`: the same for every agent with
//! `x*_ij > 0` and the same for both algorithms (S-AIMD decreases by `(1 - beta_j) x_ij` with
//! probability `lambda_ij`). Hence
//!
//! ```text
//! r_j = alpha_j / (alpha_j + (1 - beta_j) Gamma_j mu_j)
//! ```
//!
//! **Classic AIMD: the sawtooth itself.** With `lambda = 1` and common `alpha_j, beta_j` every
//! agent applies the same update, so the total demand follows a scalar recursion that does
//! not involve the costs at all: `X_j(k+1) = X_j(k) + n alpha_j` without an event and
//! `beta_j X_j(k)` with one, the bit computed from `X_j(k - d)`. The decrease acts on the
//! sawtooth's peaks (the demand keeps rising for the `d` steps the bit is in flight), not on
//! its average, which is why the balance with `X ~ C_j`,
//! `r_j ~ alpha_j n / (alpha_j n + (1 - beta_j) C_j)`, undercounts. The prediction iterates that
//! recursion, with the run's own control unit and delay, for the run's steps.
//!
//! [`EventPrediction::caveats`] lists what in a scenario or run puts it outside these
//! derivations (per-agent `alpha`/`beta`, a lossy or late channel, agents that come and go,
//! `lambda` clamped at `x*`, thresholds below 1, ...).

use crate::control::{ControlUnit, SignalPath};
use crate::error::{AimdError, Result};
use crate::model::config::{Algorithm, RunConfig};
use crate::model::control::ControlPolicy;
use crate::model::scenario::Scenario;
use crate::optimum::Optimum;
use serde::{Deserialize, Serialize};

/// Which derivation a prediction comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EventLaw {
    /// D-AIMD and S-AIMD: `r_j = alpha_j / (alpha_j + (1 - beta_j) Gamma_j mu_j)`.
    Balance,
    /// Classic AIMD: the total demand's scalar recursion, iterated.
    Sawtooth,
}

impl EventLaw {
    /// `"balance"` or `"sawtooth"`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Balance => "balance",
            Self::Sawtooth => "sawtooth",
        }
    }
}

/// The predicted capacity events of one run, per resource.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EventPrediction {
    /// The algorithm predicted for.
    pub algorithm: Algorithm,
    /// The derivation used.
    pub law: EventLaw,
    /// The run's number of steps `K`.
    pub steps: u64,
    /// Per resource, the predicted fraction of steps with an event once the start-up ramp
    /// is over: the one-bits per step the control unit sends for that resource.
    pub rate: Vec<f64>,
    /// Per resource, the predicted events of the run, counted like [`RunResult::events`]
    /// (`rate * (K - first_event)` for the balance law, the recursion's count for the sawtooth).
    ///
    /// [`RunResult::events`]: crate::RunResult::events
    pub events: Vec<f64>,
    /// Per resource, the first step `k` whose total demand `k n alpha_j` (every agent ramping
    /// up from 0) exceeds the threshold: no event is sent before it.
    pub first_event: Vec<u64>,
    /// `sum_j rate_j`: the predicted one-bits per step over all resources.
    pub bits_per_step: f64,
    /// Why the prediction may not hold for this scenario and run; empty when it does.
    pub caveats: Vec<String>,
}

/// Predicts the capacity events of `config` on `scenario` from the reference `optimum`:
/// the balance law (D-AIMD, S-AIMD) needs its prices, the sawtooth (classic AIMD) nothing
/// of it (`None` is then enough).
///
/// ```
/// use aimd_core::{Algorithm, OptimumMethod, RunConfig, Scenario, optimum, predict_events};
/// let s = Scenario::paper(1)?;
/// let o = optimum::solve(&s, OptimumMethod::Auto)?;
/// let p = predict_events(&s, &RunConfig::new(Algorithm::Deterministic, 10_000), Some(&o))?;
/// // alpha / (alpha + (1 - beta) Gamma mu) with the prices 5.824, 4.473, 4.925
/// assert!((p.rate[0] - 0.025 / (0.025 + 0.3 * o.prices[0] / 90.0)).abs() < 1e-12);
/// assert!(p.caveats.is_empty());
/// // Classic AIMD needs no optimum.
/// let c = predict_events(&s, &RunConfig::new(Algorithm::Classic, 10_000), None)?;
/// assert_eq!(c.law, aimd_core::EventLaw::Sawtooth);
/// # Ok::<(), aimd_core::AimdError>(())
/// ```
pub fn predict_events(scenario: &Scenario, config: &RunConfig, optimum: Option<&Optimum>) -> Result<EventPrediction> {
    let n = scenario.n_agents();
    let m = scenario.n_resources();
    if let Some(optimum) = optimum.filter(|o| o.prices.len() != m || o.x.len() != n * m) {
        return Err(AimdError::input(
            "optimum",
            format!(
                "computed for {} prices and {} values of x*, but the scenario has m = {m}, n = {n}",
                optimum.prices.len(),
                optimum.x.len()
            ),
        ));
    }
    let counts = optimum.map(|o| caveat_counts(scenario, &o.prices, &o.x));
    let prices = optimum.map(|o| o.prices.as_slice());
    predict_events_counted(scenario, config, prices.zip(counts.as_deref()))
}

/// Per resource `j`, of the agents whose `x*` is in `x` (column-major, `x.len() / m` agents
/// by the scenario's `m` resources: the whole `x*` or one shard's part of it): how many have
/// `x*_ij <= 0`, and how many have `Gamma_j mu_j > x*_ij > 0` (`lambda` clamped at 1), with
/// `prices` the optimum's `mu`. These are the counts behind [`predict_events`]' caveats: a
/// sharded run adds them up over its shards and hands the totals to
/// [`predict_events_counted`], so that no process needs all of `x*`.
pub fn caveat_counts(scenario: &Scenario, prices: &[f64], x: &[f64]) -> Vec<[u64; 2]> {
    let m = scenario.n_resources().max(1);
    let rows = x.len() / m;
    scenario
        .resources()
        .iter()
        .zip(prices)
        .enumerate()
        .map(|(j, (r, &mu))| {
            let column = &x[j * rows..(j + 1) * rows];
            let zero = column.iter().filter(|&&x| x <= 0.0).count() as u64;
            let clamped = column.iter().filter(|&&x| x > 0.0 && r.gamma_norm * mu > x).count() as u64;
            [zero, clamped]
        })
        .collect()
}

/// [`predict_events`] from what it needs of the optimum: its prices `mu` and, per resource,
/// the totals over all agents of [`caveat_counts`] (`(prices, counts)`, `None` without an
/// optimum). The same prediction, bit for bit, as [`predict_events`] with that optimum.
pub fn predict_events_counted(
    scenario: &Scenario,
    config: &RunConfig,
    optimum: Option<(&[f64], &[[u64; 2]])>,
) -> Result<EventPrediction> {
    let n = scenario.n_agents();
    let m = scenario.n_resources();
    if let Some((prices, counts)) = optimum.filter(|(p, c)| p.len() != m || c.len() != m) {
        return Err(AimdError::input(
            "optimum",
            format!(
                "computed for {} prices and counts of {} resources, but the scenario has m = {m}, n = {n}",
                prices.len(),
                counts.len()
            ),
        ));
    }
    config.validate(scenario)?;
    let resources = scenario.resources();
    let first_event: Vec<u64> = resources
        .iter()
        .map(|r| {
            let level = r.threshold * r.capacity;
            // Smallest k with k n alpha > level; saturating, since a level of 1e308 over a
            // small alpha is past u64::MAX (the cast saturates, the + 1 must too).
            ((level / (n as f64 * r.alpha)).floor() as u64).saturating_add(1)
        })
        .collect();
    let (law, rate, events) = match config.algorithm {
        Algorithm::Deterministic | Algorithm::Stochastic => {
            let optimum = optimum.ok_or_else(|| {
                AimdError::input(
                    "event prediction",
                    format!(
                        "the balance law of {} needs the reference prices: no optimum given",
                        config.algorithm
                    ),
                )
            })?;
            let rate: Vec<f64> = resources
                .iter()
                .zip(optimum.0)
                .map(|(r, &mu)| r.alpha / (r.alpha + (1.0 - r.beta) * r.gamma_norm * mu.max(0.0)))
                .collect();
            let events = rate
                .iter()
                .zip(&first_event)
                .map(|(&r, &k0)| r * config.steps.saturating_sub(k0) as f64)
                .collect();
            (EventLaw::Balance, rate, events)
        }
        Algorithm::Classic => {
            let counts = sawtooth_events(scenario, config);
            let rate = counts
                .iter()
                .zip(&first_event)
                .map(|(&c, &k0)| {
                    let after = config.steps.saturating_sub(k0);
                    if after == 0 { 0.0 } else { c as f64 / after as f64 }
                })
                .collect();
            (EventLaw::Sawtooth, rate, counts.iter().map(|&c| c as f64).collect())
        }
    };
    if let Some((j, v)) = rate.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(AimdError::input(
            "event prediction",
            format!("the rate of {} is {v}: the prices must be finite", resources[j].name),
        ));
    }
    Ok(EventPrediction {
        algorithm: config.algorithm,
        law,
        steps: config.steps,
        bits_per_step: rate.iter().sum(),
        rate,
        events,
        first_event,
        caveats: caveats(scenario, config, optimum),
    })
}

/// Events of classic AIMD from the total demand's scalar recursion: the run's control unit
/// and delay, every agent adding `alpha_j` or multiplying by `beta_j`.
fn sawtooth_events(scenario: &Scenario, config: &RunConfig) -> Vec<u64> {
    let resources = scenario.resources();
    let n = scenario.n_agents() as f64;
    let mut unit = ControlUnit::with_policy(resources, &config.control).with_capacity(config.capacity.clone());
    let mut path = SignalPath::new(resources.len(), config.delay);
    let mut totals = vec![0.0; resources.len()];
    for _ in 0..config.steps {
        path.transmit(unit.observe(&totals));
        for ((x, &bit), r) in totals.iter_mut().zip(path.deliver()).zip(resources) {
            *x = if bit { r.beta * *x } else { *x + n * r.alpha };
        }
    }
    unit.bits_sent().to_vec()
}

/// What puts `config` on `scenario` outside the derivations of the [module](self).
fn caveats(scenario: &Scenario, config: &RunConfig, optimum: Option<(&[f64], &[[u64; 2]])>) -> Vec<String> {
    let mut out = Vec::new();
    let agents = scenario.agents();
    if agents.alpha().is_some() || agents.beta().is_some() {
        out.push(
            "per-agent alpha or beta: the balance holds per agent with its own values, so no single rate fits \
             (the prediction uses the resources' alpha_j, beta_j)"
                .to_string(),
        );
    }
    if !config.channel.is_ideal() {
        out.push("a lossy or late channel: agents act on other bits than the ones sent".to_string());
    }
    if !config.population.is_fixed() {
        out.push("agents come and go: n and the optimum change during the run".to_string());
    }
    if !config.capacity.is_constant() {
        out.push("the capacities move: the prediction is for the scenario's constant C_j and its optimum".to_string());
    }
    let Some((_, counts)) = optimum.filter(|_| config.algorithm != Algorithm::Classic) else {
        return out;
    };
    let n = scenario.n_agents();
    for (r, &[zero, clamped]) in scenario.resources().iter().zip(counts) {
        if r.threshold < 1.0 && config.control == ControlPolicy::Fixed {
            out.push(format!(
                "{}: threshold {} < 1: the averages settle below capacity, at a lower price than mu_j",
                r.name, r.threshold
            ));
        }
        if zero > 0 {
            out.push(format!(
                "{}: {zero} of {n} agents have x* = 0: they do not settle at x* and the balance is that of the others",
                r.name
            ));
        }
        if clamped > 0 {
            out.push(format!(
                "{}: lambda = Gamma mu / x* exceeds 1 for {clamped} of {n} agents: their decrease is clamped",
                r.name
            ));
        }
    }
    out
}
