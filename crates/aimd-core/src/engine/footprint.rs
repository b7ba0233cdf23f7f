//! How much memory a run needs, estimated from its scenario and configuration before any of
//! it is allocated, and checked against the [`MemoryLimit`](crate::MemoryLimit).
//!
//! The estimate is of the peak, by part: the engine's state (`n x m` cells times the arrays
//! the engine keeps, the sliding-window history, the population and channel state, the
//! feedback path), the reference optimum, the traces and the records. Traces and records
//! are counted twice: the front ends convert them once (CSV rows, numpy arrays) while the
//! result is alive. When the total does not fit, the error names the largest part's key.

use crate::cost::CostModel;
use crate::error::Result;
use crate::limits::memory::{self, product};
use crate::model::averaging::Averaging;
use crate::model::config::{OptimumMethod, RunConfig};
use crate::model::scenario::Scenario;
use std::ops::Range;

/// Bytes per agent-resource cell of the engine: demands and averages, the result's copies of
/// them and of the gradients at the end, and the metrics' scratch.
const STATE_PER_CELL: u128 = 8 * (2 + 3 + 1);
/// Extra bytes per cell for costs whose scaling factors are precomputed (not separable).
const LAMBDA_PER_CELL: u128 = 8;
/// Bytes per record kept: the record itself and its rows in the timeseries conversion.
const RECORD_FIXED: u128 = 400;
const RECORD_PER_RESOURCE: u128 = 256;

/// One part of a run's memory, with the key that sets its size.
struct Part {
    key: &'static str,
    value: String,
    bytes: u128,
}

/// Checks that the engine's state for `config` over `scenario` fits the limit in force.
pub(crate) fn check_engine(scenario: &Scenario, config: &RunConfig) -> Result<()> {
    check_parts(engine_parts(scenario, config))
}

/// Checks that a whole run (state, optimum, traces, records) fits the limit in force.
pub(crate) fn check_run(scenario: &Scenario, config: &RunConfig) -> Result<()> {
    let mut parts = engine_parts(scenario, config);
    parts.extend(kept_parts(scenario, config, scenario.n_agents(), config.trace.len()));
    check_parts(parts)
}

/// Checks that the engine of a shard of `agents` of the scenario's agents fits the limit
/// in force (the limit of this process: each shard checks its own).
pub(crate) fn check_shard_engine(scenario: &Scenario, config: &RunConfig, agents: usize) -> Result<()> {
    check_parts(engine_parts_of(scenario, config, agents))
}

/// Checks that one shard's run fits the limit in force: its engine for its `own` agents, what
/// the whole run keeps (the records; the optimum, solved distributed for the shard's agents
/// when it is the separable price search, also re-solved as agents come and go, else
/// whole), and, on the
/// `first` shard (the one starting at agent 0, which a front end writes the results on),
/// one other shard's final arrays at a time as they arrive to be written (demand, average,
/// gradient and `x*`, `m` values each per agent, for a shard of up to one chunk more than
/// this one's: shards on chunk boundaries differ by at most a chunk), and the traces of
/// its `own` agents (the first shard: and one other shard's trace in transit).
pub(crate) fn check_shard_run(scenario: &Scenario, config: &RunConfig, own: Range<usize>) -> Result<()> {
    let (agents, first) = (own.len(), own.start == 0);
    let mut parts = engine_parts_of(scenario, config, agents);
    let distributed = scenario.agents().cost().as_separable().is_some()
        && matches!(config.optimum, Some(OptimumMethod::Auto | OptimumMethod::Separable));
    let optimum_agents = if distributed { agents } else { scenario.n_agents() };
    // The traces of its own traced agents, and on the first shard one other shard's trace
    // at a time as it arrives to be written.
    let traced = config.trace.iter().filter(|a| own.contains(a)).count();
    let arriving = usize::from(first && config.trace.iter().any(|a| !own.contains(a)));
    parts.extend(kept_parts(scenario, config, optimum_agents, traced + arriving));
    if distributed && !config.population.is_fixed() {
        // A re-solve for the participants: who of its own agents participates, and two
        // integers per chunk of all agents (combined over the shards).
        let chunks = scenario.n_agents().div_ceil(crate::exact::CHUNK_AGENTS) as u128;
        parts.push(Part {
            key: "population",
            value: format!("changes re-solving the optimum of {} agents", scenario.n_agents()),
            bytes: agents as u128 + product(&[chunks, 2 * 8]),
        });
    }
    // (A shard of all agents is the whole run: nothing arrives.)
    if first && agents < scenario.n_agents() {
        let other = (agents + crate::exact::CHUNK_AGENTS).min(scenario.n_agents()) as u128;
        let m = scenario.n_resources() as u128;
        parts.push(Part {
            key: "agents",
            value: format!(
                "{other} agents x {m} resources (another shard's final state, received by the first shard to \
                 write it)"
            ),
            bytes: product(&[other, m, 4 * 8]),
        });
    }
    check_parts(parts)
}

fn check_parts(parts: Vec<Part>) -> Result<()> {
    let total = parts.iter().fold(0u128, |a, p| a.saturating_add(p.bytes));
    let Some(largest) = parts.into_iter().max_by_key(|p| p.bytes) else {
        return Ok(());
    };
    memory::check(largest.key, largest.value, total)
}

fn engine_parts(scenario: &Scenario, config: &RunConfig) -> Vec<Part> {
    engine_parts_of(scenario, config, scenario.n_agents())
}

/// The parts of an engine running `agents` of the scenario's agents.
fn engine_parts_of(scenario: &Scenario, config: &RunConfig, agents: usize) -> Vec<Part> {
    let (n, m) = (agents as u128, scenario.n_resources() as u128);
    let cells = product(&[n, m]);
    let mut per_cell = STATE_PER_CELL;
    if scenario.agents().cost().as_separable().is_none() {
        per_cell += LAMBDA_PER_CELL;
    }
    // Per agent: participation and birth step, a faulty channel's delay and link state.
    let per_agent = 9 + 9;
    let mut parts = vec![Part {
        key: "agents",
        value: format!("{n} agents x {m} resources"),
        bytes: product(&[cells, per_cell]).saturating_add(product(&[n, per_agent])),
    }];
    if let Averaging::Window { steps } = config.averaging {
        parts.push(Part {
            key: "averaging.steps",
            value: format!("{steps} (for {n} agents x {m} resources)"),
            bytes: product(&[cells, steps as u128 + 1, 8]),
        });
    }
    let delay = config.delay as u128 + config.channel.max_extra_delay() as u128 + 1;
    // With delay >= 2 a run may advance in blocks of steps (`Engine::step_block`): each step
    // of a block keeps its partials per chunk and resource, and its bits.
    let block = if config.delay >= 2 {
        config.delay.min(crate::engine::reduction::MAX_BLOCK_STEPS) as u128
    } else {
        0
    };
    let chunks = n.div_ceil(crate::exact::CHUNK_AGENTS as u128);
    let partial = std::mem::size_of::<crate::engine::kernel::ChunkOut>() as u128;
    // The feedback path is as long as the common delay and the channel's largest extra one.
    let value = match config.channel.max_extra_delay() {
        0 => config.delay.to_string(),
        extra => format!("{} (and channel.extra_delay up to {extra} more steps)", config.delay),
    };
    parts.push(Part {
        key: "delay",
        value,
        bytes: product(&[delay, m + 24]).saturating_add(product(&[block, m, chunks.saturating_mul(partial) + 1])),
    });
    let changes = match &config.population.random {
        Some(r) => r.expected_changes(config.steps),
        None => config.population.changes.len() as u128,
    };
    parts.push(Part {
        key: if config.population.random.is_some() {
            "population.random"
        } else {
            "population"
        },
        value: format!("about {changes} joins and leaves over {} steps", config.steps),
        bytes: product(&[changes, crate::model::population::PER_CHANGE]),
    });
    parts
}

/// What a run keeps besides its engine; the optimum is solved for `optimum_agents` agents
/// here (all of them, or a shard's when the price search runs distributed), and `traced`
/// traces are held.
fn kept_parts(scenario: &Scenario, config: &RunConfig, optimum_agents: usize, traced: usize) -> Vec<Part> {
    let m = scenario.n_resources() as u128;
    let n = optimum_agents as u128;
    let steps = u128::from(config.steps);
    let mut parts = Vec::new();
    let traced = traced as u128;
    if traced > 0 {
        parts.push(Part {
            key: "trace",
            value: format!("{traced} agent(s) over {steps} steps"),
            bytes: product(&[traced, steps + 1, m, 3 * 8, 2]),
        });
    }
    let records = steps / u128::from(config.record_every.max(1)) + 2;
    parts.push(Part {
        key: "record_every",
        value: format!("{} over {steps} steps", config.record_every),
        bytes: product(&[records, RECORD_FIXED + m * RECORD_PER_RESOURCE, 2]),
    });
    if let Some(method) = config.optimum {
        let per_agent = match (method, scenario.agents().cost()) {
            (OptimumMethod::Auto | OptimumMethod::Separable, CostModel::Separable(_)) => m * 8 * 4,
            // The dual method: the answer, its warm start and trial, agent-major.
            (OptimumMethod::Dual, CostModel::Quadratic(_)) => m * 8 * 4,
            // The conic program: a block of m x m per agent, factorised.
            _ => (m * m + m) * 8 * 20,
        };
        parts.push(Part {
            key: "optimum",
            value: format!("{method:?} for {n} agents").to_ascii_lowercase(),
            bytes: product(&[n, per_agent]),
        });
    }
    parts
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::limits::memory::MemoryLimit;
    use crate::model::config::Algorithm;
    use crate::model::population::{PopulationSchedule, RandomChurn};

    #[test]
    fn the_error_names_the_largest_part() {
        let s = Scenario::paper(1).unwrap();
        let mut c = RunConfig::new(Algorithm::Deterministic, 1_000_000_000_000);
        c.trace = vec![0];
        c.record_every = 1_000_000_000;
        let e = check_run(&s, &c).unwrap_err().to_string();
        assert!(
            e.starts_with("trace = 1 agent(s) over 1000000000000 steps needs"),
            "{e}"
        );
        c.trace.clear();
        c.record_every = 1;
        let e = check_run(&s, &c).unwrap_err().to_string();
        assert!(e.starts_with("record_every = 1 over 1000000000000 steps needs"), "{e}");
        // The engine alone keeps neither.
        assert!(check_engine(&s, &c).is_ok());
        c.record_every = 1000;
        c.steps = 10_000;
        assert!(check_run(&s, &c).is_ok());
        c.averaging = Averaging::Window { steps: 1_000_000 };
        let e = MemoryLimit::bytes(1 << 30)
            .scope(|| check_engine(&s, &c))
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("averaging.steps = 1000000 (for 60 agents x 3 resources) needs"),
            "{e}"
        );
    }

    /// The feedback path's length comes from the delay and the channel's extra delay: a
    /// message about it names both, not a delay of 1 alone.
    #[test]
    fn the_delay_part_names_the_extra_delay_it_holds() {
        use crate::model::channel::{Channel, ExtraDelay};
        let s = Scenario::paper(1).unwrap();
        let mut c = RunConfig::new(Algorithm::Deterministic, 10);
        c.record_every = 10;
        c.channel = Channel {
            extra_delay: ExtraDelay::Uniform { max: 100_000 },
            ..Channel::default()
        };
        let e = MemoryLimit::bytes(1 << 20)
            .scope(|| check_engine(&s, &c))
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("delay = 1 (and channel.extra_delay up to 100000 more steps) needs"),
            "{e}"
        );
        c.channel = Channel::default();
        c.delay = 1_000_000;
        let e = MemoryLimit::bytes(1 << 20)
            .scope(|| check_engine(&s, &c))
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("delay = 1000000 needs"), "{e}");
    }

    #[test]
    fn random_churn_is_estimated_over_the_steps_given() {
        let r = RandomChurn {
            initial: 10,
            arrival_rate: 5.0,
            mean_lifetime: 1.0,
            cap: 60,
            seed: 0,
        };
        assert_eq!(r.expected_changes(100), 10 + 2 * (500 + 60));
        let slow = RandomChurn {
            mean_lifetime: 600.0,
            ..r.clone()
        };
        assert_eq!(slow.expected_changes(100), 10 + 2 * (10 + 60));
        let s = Scenario::paper(1).unwrap();
        let mut c = RunConfig::new(Algorithm::Deterministic, 1_000_000_000_000);
        c.record_every = c.steps;
        c.optimum = None;
        c.population = PopulationSchedule {
            random: Some(r),
            ..PopulationSchedule::default()
        };
        let e = check_engine(&s, &c).unwrap_err().to_string();
        assert!(e.starts_with("population.random = about "), "{e}");
        c.steps = 50;
        assert!(check_engine(&s, &c).is_ok());
    }
}
