//! How a run is carried out: algorithm, length, seed, timing and what to record.

use crate::averaging::Averaging;
use crate::channel::Channel;
use crate::controller::ControlPolicy;
use crate::error::{AimdError, Result};
use crate::population::PopulationSchedule;
use serde::{Deserialize, Serialize};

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

/// Which method computes the reference optimum (SPEC.md section 6).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OptimumMethod {
    /// The exact separable price search when every cost is separable, clarabel otherwise.
    #[default]
    Auto,
    /// The conic solve with clarabel.
    Clarabel,
    /// The exact separable price search (errors for non-separable costs).
    Separable,
}

impl OptimumMethod {
    /// Parses `auto`, `clarabel` or `separable`.
    pub fn parse(s: &str) -> Result<Self> {
        match s.to_ascii_lowercase().as_str() {
            "auto" => Ok(Self::Auto),
            "clarabel" => Ok(Self::Clarabel),
            "separable" => Ok(Self::Separable),
            _ => Err(AimdError::parameter(
                "method",
                format!("{s:?}"),
                "one of \"auto\", \"clarabel\", \"separable\"",
            )),
        }
    }
}

/// Largest feedback delay accepted (the signal path keeps `delay + 1` bit vectors).
pub const MAX_DELAY: usize = 1_000_000;

/// One run over a [`Scenario`](crate::Scenario).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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
        }
    }

    /// Checks every field; `n` is the number of agents (for `trace`).
    pub fn validate(&self, n: usize) -> Result<()> {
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
        for (k, &a) in self.trace.iter().enumerate() {
            if a >= n {
                return Err(AimdError::parameter(
                    format!("trace[{k}]"),
                    a,
                    format!("an agent index in 0..{n}"),
                ));
            }
            if self.trace[..k].contains(&a) {
                return Err(AimdError::parameter(
                    format!("trace[{k}]"),
                    a,
                    "an agent not already traced",
                ));
            }
        }
        self.population.validate(n)?;
        self.control.validate()?;
        self.channel.validate(n)?;
        self.averaging.validate(n)?;
        if let Some(t) = self.threads {
            if t == 0 || t > 4096 {
                return Err(AimdError::parameter("threads", t, "an integer in 1..=4096"));
            }
        }
        Ok(())
    }
}
