//! What a run returns.

use crate::model::config::Algorithm;
use crate::optimum::Optimum;
use crate::run::metrics::Record;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// The full trajectory of one traced agent: values at every step `0..=steps`, row-major by
/// step (`demand[k*m + j]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trace {
    /// The agent.
    pub agent: usize,
    /// `x_ij(k)`.
    pub demand: Vec<f64>,
    /// `xbar_ij(k)`.
    pub average: Vec<f64>,
    /// `grad_j f_i(xbar_i(k))`.
    pub gradient: Vec<f64>,
}

impl Trace {
    /// Number of steps held (`steps + 1` for a complete run, counting step 0).
    pub fn len(&self, m: usize) -> usize {
        self.demand.len() / m.max(1)
    }
}

/// The results of one run.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunResult {
    /// The algorithm.
    pub algorithm: Algorithm,
    /// Steps requested.
    pub requested_steps: u64,
    /// Steps carried out (less than requested when interrupted).
    pub steps: u64,
    /// Whether every requested step was carried out.
    pub complete: bool,
    /// Number of agents.
    pub n_agents: usize,
    /// Resource names.
    pub resources: Vec<String>,
    /// Capacity events (one-bits) sent per resource: the communication cost.
    pub events: Vec<u64>,
    /// Clamped `lambda` evaluations per resource.
    pub lambda_clamped: Vec<u64>,
    /// Event bits the agents missed per resource (agent-steps; 0 on a perfect channel).
    #[serde(default)]
    pub bits_lost: Vec<u64>,
    /// Metrics every `record_every` steps and at the last step.
    pub records: Vec<Record>,
    /// Trajectories of the traced agents.
    pub traces: Vec<Trace>,
    /// Final demands `x(K)`, column-major `n x m`.
    pub demand: Vec<f64>,
    /// Final averages `xbar(K)`, column-major.
    pub average: Vec<f64>,
    /// Final derivatives `grad_j f_i(xbar_i(K))`, column-major.
    pub gradient: Vec<f64>,
    /// The reference optimum, when computed: for the agents participating at the end
    /// (`None` if nobody does).
    pub optimum: Option<Arc<Optimum>>,
    /// `sum_i f_i(x*_i)` evaluated by the engine's own cost code.
    pub optimum_cost: Option<f64>,
    /// Wall time of the steps and records (not of the optimum).
    pub wall_seconds: f64,
    /// Who participated when, as carried out (a random churn as drawn for this run).
    #[serde(default)]
    pub population: crate::model::population::PopulationSchedule,
    /// How the averages followed the capacities, when they move (`None`: constant).
    #[serde(default)]
    pub tracking: Option<crate::run::tracking::Tracking>,
}

impl RunResult {
    /// The last record (always taken at the last step carried out).
    pub fn last_record(&self) -> Option<&Record> {
        self.records.last()
    }
}
