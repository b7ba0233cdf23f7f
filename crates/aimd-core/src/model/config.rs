//! How a run is carried out: algorithm, length, seed, timing and what to record.

use crate::cost::CostModel;
use crate::error::{AimdError, Result};
use crate::model::averaging::Averaging;
use crate::model::capacity::CapacitySchedule;
use crate::model::channel::Channel;
use crate::model::control::ControlPolicy;
use crate::model::population::PopulationSchedule;
use crate::model::scenario::Scenario;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// The agents' response to a capacity event.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Algorithm {
    /// D-AIMD: every agent scales down by `lambda*beta + 1 - lambda` (the paper's method).
    Deterministic,
    /// S-AIMD: with probability `lambda` an agent scales down by `beta`.
    Stochastic,
    /// Classic AIMD: `lambda = 1`, every agent scales down by `beta` (TCP-like).
    Classic,
}

impl Algorithm {
    /// The name used in files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::Deterministic => "deterministic",
            Self::Stochastic => "stochastic",
            Self::Classic => "classic",
        }
    }

    /// Parses `deterministic`/`d-aimd`, `stochastic`/`s-aimd` or `classic`.
    pub fn parse(s: &str) -> Result<Self> {
        match s.to_ascii_lowercase().as_str() {
            "deterministic" | "d-aimd" | "daimd" => Ok(Self::Deterministic),
            "stochastic" | "s-aimd" | "saimd" => Ok(Self::Stochastic),
            "classic" | "aimd" => Ok(Self::Classic),
            _ => Err(AimdError::parameter(
                "algorithm",
                format!("{s:?}"),
                "one of \"deterministic\", \"stochastic\", \"classic\"",
            )),
        }
    }
}

impl std::fmt::Display for Algorithm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Which method computes the reference optimum (docs/model.md section 6).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OptimumMethod {
    /// The exact separable price search when every cost is separable; for coupled
    /// quadratic costs the dual decomposition, falling back to clarabel if its answer does
    /// not certify.
    #[default]
    Auto,
    /// The conic solve with clarabel.
    Clarabel,
    /// The exact separable price search (errors for non-separable costs).
    Separable,
    /// The dual decomposition over agents for coupled quadratic costs: a Newton search on
    /// the prices, every agent's own `m`-variable problem solved exactly (errors for other
    /// costs).
    Dual,
}

impl OptimumMethod {
    /// Parses `auto`, `clarabel`, `separable` or `dual`.
    pub fn parse(s: &str) -> Result<Self> {
        match s.to_ascii_lowercase().as_str() {
            "auto" => Ok(Self::Auto),
            "clarabel" => Ok(Self::Clarabel),
            "separable" => Ok(Self::Separable),
            "dual" => Ok(Self::Dual),
            _ => Err(AimdError::parameter(
                "method",
                format!("{s:?}"),
                "one of \"auto\", \"clarabel\", \"separable\", \"dual\"",
            )),
        }
    }

    /// `auto`, `clarabel`, `separable` or `dual`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Auto => "auto",
            Self::Clarabel => "clarabel",
            Self::Separable => "separable",
            Self::Dual => "dual",
        }
    }
}

/// Largest feedback delay accepted (the signal path keeps `delay + 1` bit vectors).
pub const MAX_DELAY: usize = 1_000_000;

/// One run over a [`Scenario`](crate::Scenario).
///
/// Build one with [`RunConfig::new`] (every default is declared there once) and set the
/// fields that differ; the struct is `#[non_exhaustive]`, so a field added later (a new
/// stage's settings) breaks no caller.
///
/// ```
/// # use aimd_core::{Algorithm, RunConfig};
/// let mut c = RunConfig::new(Algorithm::Stochastic, 10_000);
/// c.seed = 7;
/// c.optimum = None;
/// assert_eq!((c.delay, c.record_every), (1, 10));
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub struct RunConfig {
    /// The agents' algorithm.
    pub algorithm: Algorithm,
    /// Number of steps `K >= 1`: the run takes the state from `x(0)` to `x(K)`.
    pub steps: u64,
    /// Seed of S-AIMD's draws (the other algorithms use no randomness).
    pub seed: u64,
    /// Feedback delay `d >= 0`: the bit that acts on step `k -> k+1` was computed from
    /// `x(k - d)`. The paper's timing is `d = 1`.
    pub delay: usize,
    /// Record metrics every this many steps (and always at the last step), `>= 1`.
    pub record_every: u64,
    /// Agents whose full trajectories (every step) are kept.
    pub trace: Vec<usize>,
    /// Worker threads (`None`: rayon's default, all cores).
    pub threads: Option<usize>,
    /// Compute the reference optimum and the distance metrics (`None`: off).
    pub optimum: Option<OptimumMethod>,
    /// Agents that come and go (default: a fixed population).
    #[serde(default)]
    pub population: PopulationSchedule,
    /// How the control unit sets its event levels (default: fixed `gamma_j * C_j`).
    #[serde(default)]
    pub control: ControlPolicy,
    /// Faults between the control unit and the agents (default: a perfect channel).
    #[serde(default)]
    pub channel: Channel,
    /// The agents' running average (default: the paper's full-history mean).
    #[serde(default)]
    pub averaging: Averaging,
    /// The capacities over the run, `C_j(k)` (default: the scenario's `C_j` throughout;
    /// docs/model.md section 2.3).
    #[serde(default)]
    pub capacity: Arc<CapacitySchedule>,
}

impl RunConfig {
    /// A D-AIMD/S-AIMD/classic run of `steps` steps with the paper's timing (delay 1),
    /// seed 0, a record every `max(1, steps / 1000)` steps, no traces, optimum on.
    ///
    /// ```
    /// # use aimd_core::{Algorithm, RunConfig};
    /// let c = RunConfig::new(Algorithm::Deterministic, 10_000);
    /// assert_eq!((c.delay, c.record_every), (1, 10));
    /// ```
    pub fn new(algorithm: Algorithm, steps: u64) -> Self {
        Self {
            algorithm,
            steps,
            seed: 0,
            delay: 1,
            record_every: (steps / 1000).max(1),
            trace: Vec::new(),
            threads: None,
            optimum: Some(OptimumMethod::Auto),
            population: PopulationSchedule::default(),
            control: ControlPolicy::default(),
            channel: Channel::default(),
            averaging: Averaging::default(),
            capacity: Arc::default(),
        }
    }

    /// Every check a run of this configuration on `scenario` makes before its first step
    /// (the engine, [`Simulation`](crate::Simulation) and `aimd-cli validate` all call
    /// this one function, so a configuration that validates also starts).
    pub fn validate(&self, scenario: &Scenario) -> Result<()> {
        let (n, m) = (scenario.n_agents(), scenario.n_resources());
        if self.steps == 0 {
            return Err(AimdError::parameter("steps", self.steps, "an integer >= 1"));
        }
        if self.delay > MAX_DELAY {
            return Err(AimdError::parameter(
                "delay",
                self.delay,
                format!("an integer in 0..={MAX_DELAY}"),
            ));
        }
        if self.record_every == 0 {
            return Err(AimdError::parameter(
                "record_every",
                self.record_every,
                "an integer >= 1",
            ));
        }
        let mut traced = std::collections::HashSet::with_capacity(self.trace.len());
        for (k, &a) in self.trace.iter().enumerate() {
            if a >= n {
                return Err(AimdError::parameter(
                    format!("trace[{k}]"),
                    a,
                    format!("an agent index in 0..{n}"),
                ));
            }
            if !traced.insert(a) {
                return Err(AimdError::parameter(
                    format!("trace[{k}]"),
                    a,
                    "an agent not already traced",
                ));
            }
        }
        self.population.validate(n)?;
        self.control.validate()?;
        self.capacity.validate(m)?;
        self.channel.validate(n)?;
        // The window keeps W values per agent and resource.
        self.averaging.validate(n * m)?;
        if self.optimum.is_some()
            && !self.population.is_fixed()
            && matches!(scenario.agents().cost(), CostModel::Custom(_))
        {
            // The optimum of the participants is re-solved whenever they change, and a
            // custom cost cannot be restricted to a subset of its agents.
            return Err(AimdError::parameter(
                "optimum",
                "on",
                "off for custom costs when agents come and go (the optimum of the participants cannot be solved)",
            ));
        }
        if let Some(t) = self.threads
            && (t == 0 || t > 4096)
        {
            return Err(AimdError::parameter("threads", t, "an integer in 1..=4096"));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Agents;
    use std::sync::Arc;

    fn config() -> RunConfig {
        RunConfig::new(Algorithm::Deterministic, 100)
    }

    #[test]
    fn the_window_memory_counts_agent_resource_cells() {
        // 500 agents x 3 resources x 10^6 steps x 8 bytes = 11.2 GiB; per agent only it
        // would have been 3.7 GiB, under the 4 GiB limit.
        let s = Scenario::paper_scaled(500, 1).unwrap();
        let mut c = config();
        c.averaging = Averaging::Window { steps: 1_000_000 };
        let e = c.validate(&s).unwrap_err().to_string();
        assert!(
            e.starts_with("averaging.steps = 1000000") && e.contains("11 GiB"),
            "{e}"
        );
        c.averaging = Averaging::Window { steps: 300_000 };
        c.validate(&s).unwrap();
    }

    #[test]
    fn a_duplicate_trace_names_its_second_position() {
        let s = Scenario::paper(1).unwrap();
        let mut c = config();
        c.trace = vec![3, 7, 9, 7];
        let e = c.validate(&s).unwrap_err().to_string();
        assert!(e.starts_with("trace[3] = 7 is out of range"), "{e}");
        c.trace = vec![3, 60];
        let e = c.validate(&s).unwrap_err().to_string();
        assert!(e.starts_with("trace[1] = 60") && e.contains("0..60"), "{e}");
        c.trace = (0..60).collect();
        c.validate(&s).unwrap();
    }

    #[test]
    fn the_optimum_of_custom_costs_cannot_follow_a_changing_population() {
        let separable = match Scenario::paper(1).unwrap().agents().cost() {
            crate::CostModel::Separable(f) => f.clone(),
            _ => unreachable!("the paper's costs are separable"),
        };
        struct Wrapped(Arc<crate::SeparablePolynomial>);
        impl crate::Cost for Wrapped {
            fn cost_block(&self, a: std::ops::Range<usize>, x: crate::Columns<'_>, out: &mut [f64]) -> Result<()> {
                crate::Cost::cost_block(&*self.0, a, x, out)
            }
        }
        impl crate::Gradient for Wrapped {
            fn gradient_block(
                &self,
                a: std::ops::Range<usize>,
                x: crate::Columns<'_>,
                out: crate::ColumnsMut<'_>,
            ) -> Result<()> {
                crate::Gradient::gradient_block(&*self.0, a, x, out)
            }
            fn gradient_ratio_at_zero(&self, i: usize, j: usize, x: crate::Columns<'_>) -> Option<f64> {
                crate::Gradient::gradient_ratio_at_zero(&*self.0, i, j, x)
            }
        }
        impl crate::CustomCost for Wrapped {
            fn n_agents(&self) -> usize {
                60
            }
            fn n_resources(&self) -> usize {
                3
            }
        }
        let agents = Agents::custom(Arc::new(Wrapped(separable))).unwrap();
        let s = Scenario::new(crate::Resource::paper(), agents).unwrap();
        let mut c = config();
        c.population = PopulationSchedule::default().leave_at(50, [1]);
        let e = c.validate(&s).unwrap_err().to_string();
        assert!(
            e.starts_with("optimum = on is out of range: expected off for custom costs"),
            "{e}"
        );
        c.optimum = None;
        c.validate(&s).unwrap();
        c.population = PopulationSchedule::default();
        c.optimum = Some(OptimumMethod::Auto);
        c.validate(&s).unwrap();
    }
}
