//! The run's public parameters as a welcome carries them, from a scenario and run
//! configuration (the control unit's side) and back into a scenario for an agent's own
//! cost (the agents' side).

use crate::frame::{MAX_AGENTS, MAX_RESOURCES, Mode, ResourceParams, RunParams};
use aimd_core::{Agents, Algorithm, Averaging, Resource, RunConfig, Scenario};

/// The parameters of run `run_index` of a scenario: only the resources' public parameters
/// and the run's settings, never an agent's cost. Errors name what a live run cannot carry.
pub fn run_params(scenario: &Scenario, config: &RunConfig, run_index: usize, mode: Mode) -> Result<RunParams, String> {
    let m = scenario.n_resources();
    if m > MAX_RESOURCES {
        return Err(format!(
            "a live run has at most {MAX_RESOURCES} resources (a welcome fits one datagram), this scenario has {m}"
        ));
    }
    let n = scenario.n_agents();
    if n > MAX_AGENTS {
        return Err(format!(
            "a live run has at most {MAX_AGENTS} agents, this scenario has {n}"
        ));
    }
    let (averaging, averaging_param) = match config.averaging {
        Averaging::Full => (0, 0),
        Averaging::Window { steps } => (1, steps as u64),
        Averaging::Exponential { weight } => (2, weight.to_bits()),
        other => return Err(format!("averaging {other:?} is not carried by protocol version 1")),
    };
    let algorithm = match config.algorithm {
        Algorithm::Deterministic => 0,
        Algorithm::Stochastic => 1,
        Algorithm::Classic => 2,
    };
    let delay = u32::try_from(config.delay).map_err(|_| format!("delay {} is beyond 2^32", config.delay))?;
    Ok(RunParams {
        mode,
        algorithm,
        averaging,
        averaging_param,
        n_agents: n as u32,
        delay,
        steps: config.steps,
        seed: config.seed,
        run_index: u16::try_from(run_index).map_err(|_| "more than 65536 runs".to_string())?,
        resources: scenario
            .resources()
            .iter()
            .map(|r| ResourceParams {
                capacity: r.capacity,
                alpha: r.alpha,
                beta: r.beta,
                gamma_norm: r.gamma_norm,
                threshold: r.threshold,
            })
            .collect(),
    })
}

/// The algorithm of a welcome's parameters.
pub(crate) fn algorithm(p: &RunParams) -> Algorithm {
    match p.algorithm {
        0 => Algorithm::Deterministic,
        1 => Algorithm::Stochastic,
        _ => Algorithm::Classic,
    }
}

/// The run configuration an agent with a cost of its own runs under a welcome's
/// parameters: a perfect channel and a fixed population (it comes and goes itself).
pub(crate) fn config_from_params(p: &RunParams) -> RunConfig {
    let mut c = RunConfig::new(algorithm(p), p.steps);
    c.seed = p.seed;
    c.delay = p.delay as usize;
    c.optimum = None;
    c.record_every = p.steps;
    c.threads = Some(1);
    c.averaging = match p.averaging {
        0 => Averaging::Full,
        1 => Averaging::Window {
            steps: p.averaging_param as usize,
        },
        _ => Averaging::Exponential {
            weight: f64::from_bits(p.averaging_param),
        },
    };
    c
}

/// The scenario of a welcome's resources with `agents` (holding the costs of the agent or
/// agents that run it); resources are named `r0`, `r1`, ... (names are not on the wire).
pub fn scenario_from_params(p: &RunParams, agents: Agents) -> aimd_core::Result<Scenario> {
    let resources = p
        .resources
        .iter()
        .enumerate()
        .map(|(j, r)| {
            Resource::new(format!("r{j}"), r.capacity, r.alpha, r.beta, r.gamma_norm)?.with_threshold(r.threshold)
        })
        .collect::<aimd_core::Result<Vec<_>>>()?;
    Scenario::new(resources, agents)
}

/// What differs between the parameters a control unit sent and those of this side's own
/// scenario run (`None`: the same run).
pub fn differences(got: &RunParams, want: &RunParams) -> Option<String> {
    let mut d = Vec::new();
    let mut check = |name: &str, a: String, b: String| {
        if a != b {
            d.push(format!("{name} {a} (here {b})"));
        }
    };
    check("algorithm", got.algorithm.to_string(), want.algorithm.to_string());
    check("agents", got.n_agents.to_string(), want.n_agents.to_string());
    check("delay", got.delay.to_string(), want.delay.to_string());
    check("steps", got.steps.to_string(), want.steps.to_string());
    check("seed", got.seed.to_string(), want.seed.to_string());
    check(
        "averaging",
        format!("{}/{}", got.averaging, got.averaging_param),
        format!("{}/{}", want.averaging, want.averaging_param),
    );
    check(
        "resources",
        got.resources.len().to_string(),
        want.resources.len().to_string(),
    );
    for (j, (a, b)) in got.resources.iter().zip(&want.resources).enumerate() {
        check(&format!("resource {j}"), format!("{a:?}"), format!("{b:?}"));
    }
    (!d.is_empty()).then(|| d.join(", "))
}
