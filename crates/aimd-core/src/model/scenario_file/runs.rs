//! A run as written (`[[runs]]` and `[defaults]`) and how it is resolved into a
//! [`NamedRun`]: defaults filled in, names checked, errors given the run's key path.

use super::NamedRun;
use crate::error::{AimdError, Result};
use crate::model::averaging::Averaging;
use crate::model::capacity::RawCapacity;
use crate::model::channel::Channel;
use crate::model::config::{Algorithm, OptimumMethod, RunConfig};
use crate::model::control::ControlPolicy;
use crate::model::population::{ChangeKind, PopulationChange, PopulationSchedule, RandomChurn};
use crate::model::resource::MAX_NAME_CHARS;
use crate::model::scenario::Scenario;
use serde::Deserialize;

/// Whether the reference optimum is computed, and how.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct OptimumSetting(pub(super) Option<OptimumMethod>);

impl<'de> Deserialize<'de> for OptimumSetting {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        struct V;
        impl serde::de::Visitor<'_> for V {
            type Value = OptimumSetting;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("true, false, \"auto\", \"clarabel\", \"separable\" or \"dual\"")
            }
            fn visit_bool<E: serde::de::Error>(self, v: bool) -> std::result::Result<Self::Value, E> {
                Ok(OptimumSetting(v.then_some(OptimumMethod::Auto)))
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> std::result::Result<Self::Value, E> {
                OptimumMethod::parse(v)
                    .map(|m| OptimumSetting(Some(m)))
                    .map_err(|_| E::invalid_value(serde::de::Unexpected::Str(v), &self))
            }
        }
        d.deserialize_any(V)
    }
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawRun {
    pub(super) name: Option<String>,
    pub(super) algorithm: Option<String>,
    pub(super) steps: Option<u64>,
    pub(super) seed: Option<u64>,
    pub(super) delay: Option<usize>,
    pub(super) record_every: Option<u64>,
    pub(super) trace: Option<Vec<usize>>,
    pub(super) optimum: Option<OptimumSetting>,
    pub(super) control: Option<ControlPolicy>,
    pub(super) population: Option<RawPopulation>,
    pub(super) channel: Option<Channel>,
    pub(super) averaging: Option<Averaging>,
    pub(super) capacity: Option<RawCapacity>,
}

impl RawRun {
    /// Whether this table sets the run key `key` (`None`: `key` is not a run key).
    pub(super) fn sets(&self, key: &str) -> Option<bool> {
        Some(match key {
            "name" => self.name.is_some(),
            "algorithm" => self.algorithm.is_some(),
            "steps" => self.steps.is_some(),
            "seed" => self.seed.is_some(),
            "delay" => self.delay.is_some(),
            "record_every" => self.record_every.is_some(),
            "trace" => self.trace.is_some(),
            "optimum" => self.optimum.is_some(),
            "control" => self.control.is_some(),
            "population" => self.population.is_some(),
            "channel" => self.channel.is_some(),
            "averaging" => self.averaging.is_some(),
            "capacity" => self.capacity.is_some(),
            _ => return None,
        })
    }
}

/// Run keys whose input errors (`channel.extra_delay.steps: 2 values given`) name the key
/// in their context; other contexts (`scenario subset`) are not keys.
pub(super) const CONTEXT_KEYS: [&str; 6] = ["trace", "control", "population", "channel", "averaging", "capacity"];

/// The `population` key as written, before it is drawn into a schedule:
/// `population = { leave = [{ step, agents }], join = [{ step, agents }] }` or
/// `population = { random = { initial, arrival_rate, mean_lifetime, cap, seed } }`.
/// The Python bindings read their `population={...}` dicts into this same type, so both
/// front ends accept exactly the same keys.
#[derive(Debug, Default, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawPopulation {
    #[serde(default)]
    pub(super) leave: Vec<RawChange>,
    #[serde(default)]
    pub(super) join: Vec<RawChange>,
    pub(super) random: Option<RandomChurn>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawChange {
    pub(super) step: u64,
    pub(super) agents: Vec<usize>,
}

impl RawPopulation {
    /// The schedule for `n` agents (a random churn is kept as such, drawn when the run starts
    /// over the steps it carries out); errors name their keys under `population.`.
    pub fn schedule(&self, n: usize) -> Result<PopulationSchedule> {
        if let Some(random) = &self.random {
            if !(self.leave.is_empty() && self.join.is_empty()) {
                return Err(AimdError::parameter(
                    "population.random",
                    "given with leave/join lists",
                    "either explicit leave/join lists or random, not both",
                ));
            }
            // Drawn when the run starts, over the steps it will carry out.
            random.validate(n)?;
            return Ok(PopulationSchedule {
                random: Some(random.clone()),
                ..PopulationSchedule::default()
            });
        }
        let mut changes = Vec::new();
        for (list, kind, key) in [
            (&self.leave, ChangeKind::Leave, "leave"),
            (&self.join, ChangeKind::Join, "join"),
        ] {
            for (i, c) in list.iter().enumerate() {
                // Named by the key as written (the schedule's own check counts changes).
                if let Some((k, &agent)) = c.agents.iter().enumerate().find(|(_, a)| **a >= n) {
                    return Err(AimdError::parameter(
                        format!("population.{key}[{i}].agents[{k}]"),
                        agent,
                        format!("an agent index in 0..{n}"),
                    ));
                }
                changes.extend(c.agents.iter().map(|&agent| PopulationChange {
                    step: c.step,
                    agent,
                    kind,
                }));
            }
        }
        Ok(PopulationSchedule::from_changes(changes))
    }
}

/// Default number of steps of a run that sets none.
pub(super) const DEFAULT_STEPS: u64 = 10_000;

/// What every run of a file shares besides its defaults: the file's `[capacity]` table and
/// the directory a relative trace path is looked up in.
pub(super) struct FileWide<'a> {
    pub(super) capacity: Option<&'a RawCapacity>,
    pub(super) base_dir: &'a std::path::Path,
}

/// Merges a run with the defaults and validates it; `prefix` is the run's key path.
pub(super) fn resolve(
    run: &RawRun,
    defaults: &RawRun,
    prefix: &str,
    scenario: &Scenario,
    file: &FileWide<'_>,
) -> Result<NamedRun> {
    let n = scenario.n_agents();
    // The key path of `name` (`trace[3]`, `channel.loss.p`): under the run's own key, else
    // under [defaults] when only the defaults set it.
    let path = |name: &str| {
        let key = name.split(['[', '.']).next().unwrap_or(name);
        match (run.sets(key), defaults.sets(key)) {
            (Some(false), Some(true)) => format!("defaults.{name}"),
            _ => format!("{prefix}.{name}"),
        }
    };
    let context_path = |context: &str| {
        let key = context.split(['[', '.']).next().unwrap_or(context);
        if CONTEXT_KEYS.contains(&key) {
            path(context)
        } else {
            context.to_string()
        }
    };
    let algorithm = match run.algorithm.as_ref().or(defaults.algorithm.as_ref()) {
        Some(s) => Algorithm::parse(s).map_err(|e| rename(e, |_| path("algorithm")))?,
        None => Algorithm::Deterministic,
    };
    let steps = run.steps.or(defaults.steps).unwrap_or(DEFAULT_STEPS);
    let mut config = RunConfig::new(algorithm, steps);
    if let Some(seed) = run.seed.or(defaults.seed) {
        config.seed = seed;
    }
    if let Some(delay) = run.delay.or(defaults.delay) {
        config.delay = delay;
    }
    if let Some(every) = run.record_every.or(defaults.record_every) {
        config.record_every = every;
    }
    if let Some(trace) = run.trace.as_ref().or(defaults.trace.as_ref()) {
        config.trace = trace.clone();
    }
    if let Some(OptimumSetting(o)) = run.optimum.or(defaults.optimum) {
        config.optimum = o;
    }
    if let Some(control) = run.control.as_ref().or(defaults.control.as_ref()) {
        config.control = control.clone();
    }
    if let Some(channel) = run.channel.as_ref().or(defaults.channel.as_ref()) {
        config.channel = channel.clone();
    }
    if let Some(averaging) = run.averaging.or(defaults.averaging) {
        config.averaging = averaging;
    }
    if let Some(population) = run.population.as_ref().or(defaults.population.as_ref()) {
        // The schedule's errors name their keys under `population.`.
        let under = |name: &str| {
            path(&format!(
                "population.{}",
                name.strip_prefix("population.").unwrap_or(name)
            ))
        };
        config.population = population
            .schedule(n)
            .map_err(|e| rename_context(rename(e, under), under))?;
    }
    // A run's own `capacity`, else [defaults]', else the file's [capacity] (named as such).
    let own = run.capacity.as_ref().or(defaults.capacity.as_ref());
    if let Some(raw) = own.or(file.capacity) {
        let schedule = raw.schedule(scenario.resources(), steps, file.base_dir);
        let schedule = match own {
            Some(_) => schedule.map_err(|e| rename_context(rename(e, path), context_path))?,
            None => schedule?,
        };
        config.capacity = std::sync::Arc::new(schedule);
    }
    config
        .validate(scenario)
        .map_err(|e| rename_context(rename(e, path), context_path))?;
    let name = match &run.name {
        Some(name) => {
            check_name(name)
                .map_err(|expected| AimdError::parameter(format!("{prefix}.name"), format!("{name:?}"), expected))?;
            name.clone()
        }
        None => algorithm.name().to_string(),
    };
    Ok(NamedRun { name, config })
}

/// Run names become directory names: keep them portable.
pub(super) fn check_name(name: &str) -> std::result::Result<(), String> {
    let ok = !name.is_empty()
        && name.len() <= MAX_NAME_CHARS
        && !name.starts_with('.')
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'));
    if ok {
        Ok(())
    } else {
        Err(format!(
            "1 to {MAX_NAME_CHARS} characters from A-Z a-z 0-9 - _ . (not starting with '.'), usable as a directory name"
        ))
    }
}

/// Renames the key of a parameter or memory error (other errors pass through).
pub(super) fn rename(e: AimdError, f: impl Fn(&str) -> String) -> AimdError {
    e.renamed(f)
}

/// Renames the context of an [`AimdError::InvalidInput`] (other errors pass through).
pub(super) fn rename_context(e: AimdError, f: impl Fn(&str) -> String) -> AimdError {
    match e {
        AimdError::InvalidInput { context, message } => AimdError::InvalidInput {
            context: f(&context),
            message,
        },
        other => other,
    }
}
