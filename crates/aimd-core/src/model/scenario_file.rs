//! The TOML scenario format, shared by the command-line tool and the Python bindings.
//!
//! A scenario file names the resources, the agents and one or several runs over them:
//!
//! ```toml
//! [[resources]]
//! name = "RAM"
//! capacity = 32
//! alpha = 0.025
//! beta = 0.7
//! gamma_norm = 0.011111111111111112   # the paper's Gamma = 1/90 ("Gamma" is accepted too)
//! threshold = 1.0                     # optional, gamma_j in (0, 1], default 1
//!
//! [agents]
//! tourist = { count = 60, seed = 1 }  # or: csv = "agents.csv" (relative to this file)
//!
//! [defaults]                          # optional: values every run inherits
//! steps = 30000
//!
//! [[runs]]
//! name = "d-aimd"
//! algorithm = "deterministic"
//! ```
//!
//! Every key, its type, default and range is documented in `docs/cli.md`. Unknown keys are
//! errors, TOML syntax errors keep the parser's line and column, and values outside their
//! range are reported with their key path (e.g. `resources[1].beta`).

use crate::cost::{read_terms_csv, read_terms_csv_over, read_terms_csv_window, read_terms_csv_window_over};
use crate::error::{AimdError, Result};
use crate::limits::bounded::{max_scenario_bytes, read_text};
use crate::model::averaging::Averaging;
use crate::model::channel::Channel;
use crate::model::config::{Algorithm, OptimumMethod, RunConfig};
use crate::model::control::ControlPolicy;
use crate::model::population::{ChangeKind, PopulationChange, PopulationSchedule, RandomChurn};
use crate::model::resource::{MAX_NAME_CHARS, Resource};
use crate::model::scenario::{Agents, Scenario};
use crate::model::sweep::{MAX_RUNS, SweepSpec, SweepValue};
use serde::Deserialize;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// One named run of a scenario file.
#[derive(Debug, Clone, PartialEq)]
pub struct NamedRun {
    /// The run's name: also the name of its output directory.
    pub name: String,
    /// The run's configuration (validated against the scenario).
    pub config: RunConfig,
}

/// Where a scenario file's agents come from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum AgentSource {
    /// The paper's tourist generator.
    Tourist {
        /// Number of agents.
        count: usize,
        /// Seed of the draw.
        seed: u64,
    },
    /// A terms CSV (`agent,resource,coef,power`); the path as resolved against the
    /// scenario file's directory.
    Csv(PathBuf),
}

/// A parsed and validated scenario file: the scenario and its runs.
#[derive(Debug, Clone)]
pub struct ScenarioFile {
    /// Resources and agents, shared by every run.
    pub scenario: Arc<Scenario>,
    /// The runs, in file order (at least one; names are unique).
    pub runs: Vec<NamedRun>,
    /// Where the agents came from.
    pub agents: AgentSource,
    /// The `[sweep]` table: when present, `runs` holds the one base run (from `[defaults]`)
    /// the sweep varies.
    pub sweep: Option<SweepSpec>,
}

impl ScenarioFile {
    /// Reads and validates the scenario file at `path`; an agents CSV is looked up relative
    /// to the file's directory.
    pub fn from_path(path: &Path) -> Result<ScenarioFile> {
        Self::from_path_window(path, None)
    }

    /// [`from_path`](Self::from_path) holding the costs of a window of the agents only (one
    /// rank of a sharded run): `window(n)` gives the global agents to keep of the file's
    /// `n`. Tourist costs are drawn for the window alone (the same draws,
    /// [`Tourist::costs_window`](crate::Tourist::costs_window)); a terms CSV is streamed and
    /// only the window's terms kept ([`read_terms_csv_window`]). Separable costs only (both
    /// sources are).
    pub fn from_path_window(
        path: &Path,
        window: Option<&dyn Fn(usize) -> std::ops::Range<usize>>,
    ) -> Result<ScenarioFile> {
        // Bounded, so that a file that never ends fails fast.
        let text = read_text(path, max_scenario_bytes())?;
        let base = match path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p,
            _ => Path::new("."),
        };
        Self::parse(&text, base, &path.display().to_string(), window)
    }

    /// Parses and validates scenario text. `base_dir` resolves a relative agents CSV path;
    /// `origin` (a file name, or e.g. `<string>`) prefixes TOML syntax errors.
    ///
    /// ```
    /// # use aimd_core::ScenarioFile;
    /// # use std::path::Path;
    /// let file = ScenarioFile::from_toml_str(aimd_core::example_scenario(), Path::new("."), "example")?;
    /// assert_eq!(file.scenario.n_agents(), 60);
    /// assert_eq!(file.runs.len(), 2);
    /// let err = ScenarioFile::from_toml_str("[[resources]]\nname = ", Path::new("."), "bad.toml").unwrap_err();
    /// assert!(err.to_string().contains("line 2, column 8"), "{err}");
    /// # Ok::<(), aimd_core::AimdError>(())
    /// ```
    pub fn from_toml_str(text: &str, base_dir: &Path, origin: &str) -> Result<ScenarioFile> {
        Self::parse(text, base_dir, origin, None)
    }

    fn parse(
        text: &str,
        base_dir: &Path,
        origin: &str,
        window: Option<&dyn Fn(usize) -> std::ops::Range<usize>>,
    ) -> Result<ScenarioFile> {
        let raw: RawFile = toml::from_str(text).map_err(|e| AimdError::input(origin, e.to_string().trim_end()))?;
        let (agents, source) = raw.agents.load(base_dir, window, raw.resources.len())?;
        let resources: Vec<Resource> = raw.resources.into_iter().map(RawResource::into_resource).collect();
        let scenario = Arc::new(Scenario::new(resources, agents)?);
        let mut runs = Vec::new();
        if raw.runs.is_empty() {
            runs.push(resolve(&RawRun::default(), &raw.defaults, "defaults", &scenario)?);
        } else {
            if raw.defaults.name.is_some() {
                return Err(AimdError::parameter(
                    "defaults.name",
                    format!("{:?}", raw.defaults.name.unwrap_or_default()),
                    "no name in [defaults]: give each [[runs]] table its own name",
                ));
            }
            for (i, run) in raw.runs.iter().enumerate() {
                runs.push(resolve(run, &raw.defaults, &format!("runs[{i}]"), &scenario)?);
            }
        }
        for (i, run) in runs.iter().enumerate() {
            if let Some(first) = runs[..i].iter().position(|o| o.name.eq_ignore_ascii_case(&run.name)) {
                return Err(AimdError::parameter(
                    format!("runs[{i}].name"),
                    format!("{:?}", run.name),
                    format!(
                        "a name not used by another run (runs[{first}] is {:?}; names are output directories, \
                         compared ignoring case; an unnamed run is named after its algorithm)",
                        runs[first].name
                    ),
                ));
            }
        }
        let sweep = match raw.sweep {
            None => None,
            Some(sw) => {
                if !raw.runs.is_empty() {
                    return Err(AimdError::input(
                        "sweep",
                        "a file with [sweep] has no [[runs]]: its base run is [defaults], and the sweep varies \
                         it (sweep `algorithm` to compare algorithms)",
                    ));
                }
                let spec = sw.into_spec()?;
                // Every run is checked now, so that `validate` reports what `run` would.
                spec.build(scenario.clone(), runs[0].config.clone())?;
                runs[0].name = "sweep".into();
                Some(spec)
            }
        };
        Ok(ScenarioFile {
            scenario,
            runs,
            agents: source,
            sweep,
        })
    }
}

/// A commented example scenario (the paper's experiment, shorter), for `aimd-cli init`.
pub fn example_scenario() -> &'static str {
    EXAMPLE
}

const EXAMPLE: &str = r#"# aimd scenario: resources, agents and the runs to carry out over them.
# Run it with `aimd-cli run FILE`; check it with `aimd-cli validate FILE`.
# Every key is documented in docs/cli.md. Unknown keys are errors.

# One [[resources]] table per shared resource, in order (the agents' resource 0, 1, ...).
[[resources]]
name = "RAM"                        # used in the output files; unique, non-empty
capacity = 32                       # C_j > 0
alpha = 0.025                       # additive increase alpha_j > 0
beta = 0.7                          # multiplicative decrease beta_j in [0, 1)
gamma_norm = 0.011111111111111112   # Gamma_j > 0 (here 1/90); the key "Gamma" is accepted too
threshold = 1.0                     # optional: events when demand > threshold * capacity, (0, 1]

[[resources]]
name = "CPU"
capacity = 20
alpha = 0.02
beta = 0.85
gamma_norm = 0.011111111111111112

[[resources]]
name = "disk"
capacity = 25
alpha = 0.0225
beta = 0.75
gamma_norm = 0.011111111111111112

# The agents: either the paper's tourist costs (3 resources: RAM, CPU, disk) ...
[agents]
tourist = { count = 60, seed = 1 }
# ... or separable polynomial costs from a CSV with header agent,resource,coef,power
# (one row per term c * x^p; path relative to this file):
# csv = "agents.csv"

# Values every run inherits unless it sets its own (all optional).
[defaults]
steps = 5000          # K >= 1
record_every = 10     # metrics every this many steps (default: max(1, steps / 1000))
delay = 1             # feedback delay in steps; 1 is the paper's timing
trace = [42]          # agents whose every step is written to traces.csv
optimum = true        # true (= "auto"), false, "auto", "clarabel", "separable" or "dual"
# control = { policy = "integral", gain = 0.01 }  # thresholds that hold capacity (default: fixed)
# population = { leave = [{ step = 2500, agents = [0, 4, 8] }], join = [{ step = 4000, agents = [59] }] }
#                       # agents that come and go (an agent whose first change is a join starts absent),
#                       # or { random = { initial, arrival_rate, mean_lifetime, cap, seed } }
# channel = { loss = { model = "independent", p = 0.1 }, extra_delay = { model = "uniform", max = 3 } }
#                       # a lossy, late channel (loss models: independent, gilbert_elliott)
# averaging = { kind = "exponential", weight = 0.001 }  # or { kind = "window", steps = 500 }; default full

# One [[runs]] table per run; each writes its own output directory named after it.
[[runs]]
name = "d-aimd"
algorithm = "deterministic"   # "deterministic" (D-AIMD), "stochastic" (S-AIMD) or "classic"

[[runs]]
name = "s-aimd"
algorithm = "stochastic"
seed = 7                      # seed of S-AIMD's random draws (default 0)
"#;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    resources: Vec<RawResource>,
    agents: RawAgents,
    #[serde(default)]
    defaults: RawRun,
    #[serde(default)]
    runs: Vec<RawRun>,
    sweep: Option<RawSweep>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSweep {
    grid: Option<Ordered<Vec<SweepValue>>>,
    points: Option<Vec<Ordered<SweepValue>>>,
    seeds: Option<RawSeeds>,
}

/// `seeds = 1000` (seeds 0 to 999) or `seeds = [1, 2, 3]`.
#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum RawSeeds {
    Count(u64),
    List(Vec<u64>),
}

/// A TOML table's entries in file order (toml's `preserve_order` keeps it): the grid's order is the
/// order of the runs.
#[derive(Debug)]
struct Ordered<V>(Vec<(String, V)>);

impl<'de, V: Deserialize<'de>> Deserialize<'de> for Ordered<V> {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        struct Visit<V>(std::marker::PhantomData<V>);
        impl<'de, V: Deserialize<'de>> serde::de::Visitor<'de> for Visit<V> {
            type Value = Ordered<V>;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("a table of settings")
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(self, mut map: A) -> std::result::Result<Self::Value, A::Error> {
                let mut out = Vec::new();
                while let Some((k, v)) = map.next_entry::<String, V>()? {
                    out.push((k, v));
                }
                Ok(Ordered(out))
            }
        }
        d.deserialize_map(Visit(std::marker::PhantomData))
    }
}

impl RawSweep {
    fn into_spec(self) -> Result<SweepSpec> {
        // A count is checked before its seeds are made: `seeds = 1000000000000` is a message,
        // not an allocation of 8 TB.
        if let Some(RawSeeds::Count(n)) = &self.seeds
            && *n > MAX_RUNS as u64
        {
            return Err(AimdError::parameter(
                "sweep.seeds",
                n,
                format!("a count of at most {MAX_RUNS} (a sweep has at most {MAX_RUNS} runs)"),
            ));
        }
        let seeds = self.seeds.map(|s| match s {
            RawSeeds::Count(n) => (0..n).collect(),
            RawSeeds::List(v) => v,
        });
        if seeds.as_ref().is_some_and(Vec::is_empty) {
            return Err(AimdError::parameter("sweep.seeds", "0 seeds", "at least one seed"));
        }
        match (self.grid, self.points) {
            (Some(_), Some(_)) => Err(AimdError::input("sweep", "give either `grid` or `points`, not both")),
            (None, Some(points)) => {
                let columns: Vec<String> = points
                    .first()
                    .map_or(Vec::new(), |p| p.0.iter().map(|(k, _)| k.clone()).collect());
                let mut rows = Vec::with_capacity(points.len());
                for (p, point) in points.into_iter().enumerate() {
                    let mut row = Vec::with_capacity(columns.len());
                    for c in &columns {
                        let v = point.0.iter().find(|(k, _)| k == c).map(|(_, v)| v.clone());
                        row.push(v.ok_or_else(|| {
                            AimdError::input(
                                format!("sweep.points[{p}]"),
                                format!(
                                    "sets no {c}: every point sets the same settings as the first ({})",
                                    columns.join(", ")
                                ),
                            )
                        })?);
                    }
                    if let Some((k, _)) = point.0.iter().find(|(k, _)| !columns.contains(k)) {
                        return Err(AimdError::input(
                            format!("sweep.points[{p}]"),
                            format!(
                                "sets {k}, which the first point does not ({}): every point sets the same settings",
                                columns.join(", ")
                            ),
                        ));
                    }
                    rows.push(row);
                }
                Ok(SweepSpec {
                    columns,
                    values: rows,
                    is_points: true,
                    seeds,
                })
            }
            (grid, None) => {
                let grid = grid.map_or(Vec::new(), |g| g.0);
                if grid.is_empty() && seeds.is_none() {
                    return Err(AimdError::input(
                        "sweep",
                        "give `grid`, `points` or `seeds`: nothing to sweep",
                    ));
                }
                let (columns, values) = grid.into_iter().unzip();
                Ok(SweepSpec {
                    columns,
                    values,
                    is_points: false,
                    seeds,
                })
            }
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawResource {
    name: String,
    capacity: f64,
    alpha: f64,
    beta: f64,
    #[serde(alias = "Gamma")]
    gamma_norm: f64,
    #[serde(default = "one")]
    threshold: f64,
}

fn one() -> f64 {
    1.0
}

impl RawResource {
    /// Unvalidated: [`Scenario::new`] checks every field under `resources[j]`.
    fn into_resource(self) -> Resource {
        Resource {
            name: self.name,
            capacity: self.capacity,
            alpha: self.alpha,
            beta: self.beta,
            gamma_norm: self.gamma_norm,
            threshold: self.threshold,
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawAgents {
    tourist: Option<RawTourist>,
    csv: Option<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTourist {
    count: usize,
    #[serde(default)]
    seed: u64,
}

impl RawAgents {
    /// The agents of a file with `resources` `[[resources]]` tables (a terms CSV's resource
    /// indices are checked against them, naming the line; none: the scenario says so).
    fn load(
        &self,
        base_dir: &Path,
        window: Option<&dyn Fn(usize) -> std::ops::Range<usize>>,
        resources: usize,
    ) -> Result<(Agents, AgentSource)> {
        match (&self.tourist, &self.csv) {
            (Some(t), None) => {
                let agents = match window {
                    None => Agents::tourist(t.count, t.seed),
                    // A count of 0 is refused by the draw, before any window is asked for.
                    Some(w) if t.count > 0 => Agents::tourist_window(t.count, t.seed, w(t.count)),
                    Some(_) => Agents::tourist(t.count, t.seed),
                };
                let agents = agents.map_err(|e| {
                    rename(e, |name| match name {
                        "agents.count" => "agents.tourist.count".into(),
                        other => format!("agents.tourist.{other}"),
                    })
                })?;
                Ok((
                    agents,
                    AgentSource::Tourist {
                        count: t.count,
                        seed: t.seed,
                    },
                ))
            }
            (None, Some(csv)) => {
                if csv.trim().is_empty() {
                    return Err(AimdError::parameter(
                        "agents.csv",
                        "\"\"",
                        "the path of a terms CSV file",
                    ));
                }
                let path = base_dir.join(csv);
                let costs = match (window, resources) {
                    (None, 0) => read_terms_csv(&path)?,
                    (None, m) => read_terms_csv_over(&path, m)?,
                    // Streamed: a rank holds its window's terms only, never the whole file.
                    (Some(w), 0) => read_terms_csv_window(&path, w)?,
                    (Some(w), m) => read_terms_csv_window_over(&path, w, m)?,
                };
                Ok((Agents::separable(costs), AgentSource::Csv(path)))
            }
            _ => Err(AimdError::input(
                "agents",
                "give exactly one of `tourist = { count = N, seed = S }` or `csv = \"file.csv\"`",
            )),
        }
    }
}

/// Whether the reference optimum is computed, and how.
#[derive(Debug, Clone, Copy, PartialEq)]
struct OptimumSetting(Option<OptimumMethod>);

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
struct RawRun {
    name: Option<String>,
    algorithm: Option<String>,
    steps: Option<u64>,
    seed: Option<u64>,
    delay: Option<usize>,
    record_every: Option<u64>,
    trace: Option<Vec<usize>>,
    optimum: Option<OptimumSetting>,
    control: Option<ControlPolicy>,
    population: Option<RawPopulation>,
    channel: Option<Channel>,
    averaging: Option<Averaging>,
}

impl RawRun {
    /// Whether this table sets the run key `key` (`None`: `key` is not a run key).
    fn sets(&self, key: &str) -> Option<bool> {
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
            _ => return None,
        })
    }
}

/// Run keys whose input errors (`channel.extra_delay.steps: 2 values given`) name the key
/// in their context; other contexts (`scenario subset`) are not keys.
const CONTEXT_KEYS: [&str; 5] = ["trace", "control", "population", "channel", "averaging"];

/// The `population` key as written, before it is drawn into a schedule:
/// `population = { leave = [{ step, agents }], join = [{ step, agents }] }` or
/// `population = { random = { initial, arrival_rate, mean_lifetime, cap, seed } }`.
/// The Python bindings read their `population={...}` dicts into this same type, so both
/// front ends accept exactly the same keys.
#[derive(Debug, Default, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawPopulation {
    #[serde(default)]
    leave: Vec<RawChange>,
    #[serde(default)]
    join: Vec<RawChange>,
    random: Option<RandomChurn>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawChange {
    step: u64,
    agents: Vec<usize>,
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
const DEFAULT_STEPS: u64 = 10_000;

/// Merges a run with the defaults and validates it; `prefix` is the run's key path.
fn resolve(run: &RawRun, defaults: &RawRun, prefix: &str, scenario: &Scenario) -> Result<NamedRun> {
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
fn check_name(name: &str) -> std::result::Result<(), String> {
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
fn rename(e: AimdError, f: impl Fn(&str) -> String) -> AimdError {
    e.renamed(f)
}

/// Renames the context of an [`AimdError::InvalidInput`] (other errors pass through).
fn rename_context(e: AimdError, f: impl Fn(&str) -> String) -> AimdError {
    match e {
        AimdError::InvalidInput { context, message } => AimdError::InvalidInput {
            context: f(&context),
            message,
        },
        other => other,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const RES: &str = r#"
[[resources]]
name = "RAM"
capacity = 32
alpha = 0.025
beta = 0.7
gamma_norm = 0.011111111111111112

[[resources]]
name = "CPU"
capacity = 20.0
alpha = 0.02
beta = 0.85
Gamma = 0.011111111111111112
threshold = 0.9

[[resources]]
name = "disk"
capacity = 25
alpha = 0.0225
beta = 0.75
gamma_norm = 0.011111111111111112
"#;

    fn parse(text: &str) -> Result<ScenarioFile> {
        ScenarioFile::from_toml_str(text, Path::new("."), "test.toml")
    }

    fn with_agents(extra: &str) -> String {
        format!("{RES}\n[agents]\ntourist = {{ count = 60, seed = 1 }}\n{extra}")
    }

    fn err(text: &str) -> String {
        parse(text).unwrap_err().to_string()
    }

    /// `line L, column` for the 1-based line of the last occurrence of `needle` in `text`.
    fn at(text: &str, needle: &str) -> String {
        let line = text[..text.rfind(needle).unwrap()].matches('\n').count() + 1;
        format!("line {line}, column")
    }

    #[test]
    fn example_parses_to_the_paper_setup() {
        let f = parse(example_scenario()).unwrap();
        assert_eq!(f.scenario.resources(), Resource::paper().as_slice());
        assert_eq!(f.scenario.n_agents(), 60);
        let names: Vec<_> = f.runs.iter().map(|r| r.name.as_str()).collect();
        assert_eq!(names, ["d-aimd", "s-aimd"]);
        assert_eq!(f.runs[0].config.algorithm, Algorithm::Deterministic);
        assert_eq!(f.runs[1].config.algorithm, Algorithm::Stochastic);
        assert_eq!((f.runs[1].config.seed, f.runs[0].config.seed), (7, 0));
        for r in &f.runs {
            assert_eq!(r.config.steps, 5000);
            assert_eq!(r.config.record_every, 10);
            assert_eq!(r.config.trace, vec![42]);
            assert_eq!(r.config.optimum, Some(OptimumMethod::Auto));
        }
        assert_eq!(f.agents, AgentSource::Tourist { count: 60, seed: 1 });
    }

    #[test]
    fn resources_accept_integers_the_gamma_alias_and_a_threshold() {
        let f = parse(&with_agents("")).unwrap();
        let r = f.scenario.resources();
        assert_eq!(r[0].capacity, 32.0);
        assert_eq!(r[1].gamma_norm, 1.0 / 90.0);
        assert_eq!((r[0].threshold, r[1].threshold), (1.0, 0.9));
    }

    #[test]
    fn no_runs_gives_one_run_from_the_defaults() {
        let f = parse(&with_agents(
            "[defaults]\nsteps = 2500\nalgorithm = \"s-aimd\"\noptimum = false\n",
        ))
        .unwrap();
        assert_eq!(f.runs.len(), 1);
        let r = &f.runs[0];
        assert_eq!(r.name, "stochastic");
        assert_eq!(r.config.steps, 2500);
        assert_eq!(r.config.record_every, 2);
        assert_eq!(r.config.delay, 1);
        assert_eq!(r.config.optimum, None);
        let f = parse(&with_agents("")).unwrap();
        assert_eq!(
            f.runs[0].config,
            RunConfig::new(Algorithm::Deterministic, DEFAULT_STEPS)
        );
    }

    #[test]
    fn runs_override_defaults() {
        let f = parse(&with_agents(
            "[defaults]\nsteps = 100\ndelay = 2\noptimum = \"separable\"\n\
             [[runs]]\nname = \"a\"\n[[runs]]\nname = \"b\"\nsteps = 50\ndelay = 0\noptimum = \"clarabel\"\n",
        ))
        .unwrap();
        let (a, b) = (&f.runs[0].config, &f.runs[1].config);
        assert_eq!((a.steps, a.delay, a.optimum), (100, 2, Some(OptimumMethod::Separable)));
        assert_eq!((b.steps, b.delay, b.optimum), (50, 0, Some(OptimumMethod::Clarabel)));
    }

    #[test]
    fn syntax_errors_keep_line_and_column() {
        let text = format!("{RES}\n[agents\n");
        let e = err(&text);
        assert!(e.starts_with("test.toml: TOML parse error at "), "{e}");
        assert!(e.contains(&at(&text, "[agents")), "{e}");
    }

    #[test]
    fn bad_values_name_the_key_path_value_and_range() {
        let text = with_agents("").replace("beta = 0.85", "beta = 1.5");
        let e = err(&text);
        assert_eq!(
            e,
            "resources[1].beta = 1.5 is out of range: expected a number in [0, 1)"
        );
        let e = err(&with_agents("").replace("capacity = 25", "capacity = -3"));
        assert!(
            e.starts_with("resources[2].capacity = -3 is out of range: expected"),
            "{e}"
        );
        let e = err(&with_agents("").replace("threshold = 0.9", "threshold = 0"));
        assert!(e.starts_with("resources[1].threshold = 0 is out of range"), "{e}");
        let e = err(&with_agents("[[runs]]\nname = \"x\"\nsteps = 0\n"));
        assert!(e.starts_with("runs[0].steps = 0 is out of range"), "{e}");
        let e = err(&with_agents("[defaults]\nrecord_every = 0\n[[runs]]\nname = \"x\"\n"));
        assert!(e.starts_with("defaults.record_every = 0 is out of range"), "{e}");
        let e = err(&with_agents(
            "[defaults]\ntrace = [3]\n[[runs]]\n[[runs]]\nalgorithm = \"stochastic\"\ntrace = [1, 60]\n",
        ));
        assert!(
            e.starts_with("runs[1].trace[1] = 60 is out of range: expected an agent index in 0..60"),
            "{e}"
        );
        let e = err(&with_agents("[[runs]]\nalgorithm = \"fast\"\n"));
        assert!(e.starts_with("runs[0].algorithm = \"fast\""), "{e}");
        let e = err(&with_agents("[[runs]]\nname = \"../up\"\n"));
        assert!(e.starts_with("runs[0].name = \"../up\""), "{e}");
        let e = err(&format!("{RES}\n[agents]\ntourist = {{ count = 0 }}\n"));
        assert!(e.starts_with("agents.tourist.count = 0 is out of range"), "{e}");
    }

    #[test]
    fn type_errors_and_unknown_keys_point_at_the_line() {
        let text = with_agents("[[runs]]\nsteps = \"many\"\n");
        let e = err(&text);
        assert!(e.contains(&at(&text, "steps")) && e.contains("expected u64"), "{e}");
        let text = with_agents("[[runs]]\nstesp = 10\n");
        let e = err(&text);
        assert!(
            e.contains("unknown field `stesp`") && e.contains(&at(&text, "stesp")),
            "{e}"
        );
        let text = with_agents("").replace("alpha = 0.02\n", "alpha = 0.02\nbeat = 1\n");
        let e = err(&text);
        assert!(
            e.contains("unknown field `beat`") && e.contains(&at(&text, "beat")),
            "{e}"
        );
        let e = err(&with_agents("[[runs]]\noptimum = \"maybe\"\n"));
        assert!(e.contains("\"clarabel\""), "{e}");
        let text = with_agents("[defaults]\nsteps = -5\n");
        let e = err(&text);
        assert!(e.contains(&at(&text, "steps")), "{e}");
        let e = err("[agents]\ntourist = { count = 5 }\n");
        assert!(e.contains("missing field `resources`"), "{e}");
    }

    #[test]
    fn duplicate_and_defaulted_run_names() {
        let f = parse(&with_agents("[[runs]]\n[[runs]]\nalgorithm = \"stochastic\"\n")).unwrap();
        assert_eq!(f.runs[0].name, "deterministic");
        assert_eq!(f.runs[1].name, "stochastic");
        let e = err(&with_agents("[[runs]]\nname = \"A\"\n[[runs]]\nname = \"a\"\n"));
        assert!(e.starts_with("runs[1].name = \"a\""), "{e}");
        let e = err(&with_agents("[defaults]\nname = \"a\"\n[[runs]]\n"));
        assert!(e.starts_with("defaults.name"), "{e}");
    }

    #[test]
    fn agents_need_exactly_one_source_and_csv_paths_are_relative() {
        let e = err(&format!("{RES}\n[agents]\n"));
        assert!(e.contains("exactly one"), "{e}");
        let dir = std::env::temp_dir().join(format!("aimd-scenario-file-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let text = format!("{RES}\n[agents]\ncsv = \"costs.csv\"\n");
        let e = ScenarioFile::from_toml_str(&text, &dir, "x.toml").unwrap_err();
        assert!(e.is_input_error());
        assert!(
            e.to_string().contains(&dir.join("costs.csv").display().to_string()),
            "{e}"
        );
        let mut csv = String::from("agent,resource,coef,power\n");
        for i in 0..4 {
            for j in 0..3 {
                csv.push_str(&format!("{i},{j},{},2\n", i + j + 1));
            }
        }
        std::fs::write(dir.join("costs.csv"), csv).unwrap();
        std::fs::write(dir.join("s.toml"), &text).unwrap();
        let f = ScenarioFile::from_path(&dir.join("s.toml")).unwrap();
        assert_eq!(f.scenario.n_agents(), 4);
        assert_eq!(f.agents, AgentSource::Csv(dir.join("costs.csv")));
        // Two resources for costs over three is an input error naming the first row beyond them.
        let two = format!(
            "{}\n[agents]\ncsv = \"costs.csv\"\n",
            &RES[..RES.rfind("[[resources]]").unwrap()]
        );
        let e = ScenarioFile::from_toml_str(&two, &dir, "x.toml").unwrap_err();
        assert!(
            e.to_string().contains(
                "costs.csv:4: resource = 2 is out of range: expected an index of the scenario's 2 [[resources]]"
            ),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn control_policy_per_run_or_from_defaults_with_key_paths() {
        use crate::model::control::ControlPolicy;
        let file = parse(&with_agents(
            "[defaults]\ncontrol = { policy = \"integral\", gain = 0.01 }\n\
             [[runs]]\nname = \"a\"\n\
             [[runs]]\nname = \"b\"\ncontrol = { policy = \"integral\", gain = 0.1, min_threshold = 0.9, max_threshold = 1.2 }\n\
             [[runs]]\nname = \"c\"\ncontrol = { policy = \"fixed\" }\n",
        ))
        .unwrap();
        let c: Vec<&ControlPolicy> = file.runs.iter().map(|r| &r.config.control).collect();
        assert_eq!(c[0], &ControlPolicy::integral(0.01));
        assert_eq!(
            c[1],
            &ControlPolicy::Integral {
                gain: 0.1,
                min_threshold: 0.9,
                max_threshold: 1.2
            }
        );
        assert_eq!(c[2], &ControlPolicy::Fixed);
        let plain = parse(&with_agents("")).unwrap();
        assert_eq!(plain.runs[0].config.control, ControlPolicy::Fixed);

        let e = err(&with_agents(
            "[defaults]\ncontrol = { policy = \"integral\", gain = -1 }\n",
        ));
        assert_eq!(
            e,
            "defaults.control.gain = -1 is out of range: expected a finite number in (0, 1]"
        );
        let e = err(&with_agents(
            "[[runs]]\ncontrol = { policy = \"integral\", gain = 0.01, min_threshold = 0.9, max_threshold = 0.8 }\n",
        ));
        assert!(
            e.starts_with("runs[0].control.max_threshold = 0.8 is out of range"),
            "{e}"
        );
        let e = err(&with_agents(
            "[defaults]\ncontrol = { policy = \"integral\", gain = 0.01 }\n\
             [[runs]]\ncontrol = { policy = \"integral\", gain = 0.01, min_threshold = 0 }\n",
        ));
        assert!(
            e.starts_with("runs[0].control.min_threshold = 0 is out of range"),
            "{e}"
        );
        for bad in [
            "control = { policy = \"integral\", gain = 0.01, gian = 2 }",
            "control = { policy = \"pid\" }",
            "control = { policy = \"integral\" }",
            "control = { gain = 0.01 }",
        ] {
            let text = with_agents(&format!("[[runs]]\n{bad}\n"));
            let e = err(&text);
            assert!(e.contains(&at(&text, "control")), "{bad}: {e}");
        }
    }

    #[test]
    fn variants_without_parameters_reject_stray_keys() {
        for (bad, key, stray, said) in [
            (
                "control = { policy = \"fixed\", gain = 0.01 }",
                "control",
                "gain",
                "policy `fixed` takes no parameters; `gain` is a parameter of policy `integral`",
            ),
            (
                "control = { policy = \"fixed\", gian = 0.01 }",
                "control",
                "gian",
                "policy `fixed` takes no parameters; no policy takes `gian` (policy `integral` takes `gain`, ",
            ),
            (
                "channel = { loss = { model = \"none\", p = 0.5 } }",
                "loss",
                "p",
                "loss model `none` takes no parameters; `p` is a parameter of loss model `independent`",
            ),
            (
                "channel = { extra_delay = { model = \"none\", steps = [1, 2] } }",
                "extra_delay",
                "steps",
                "extra_delay model `none` takes no parameters; `steps` is a parameter of extra_delay model \
                 `per_agent`",
            ),
            (
                "averaging = { kind = \"full\", weight = 0.5 }",
                "averaging",
                "weight",
                "averaging kind `full` takes no parameters; `weight` is a parameter of averaging kind `exponential`",
            ),
        ] {
            let text = with_agents(&format!("[[runs]]\n{bad}\n"));
            let e = err(&text);
            assert!(
                e.contains(&format!("unknown field `{stray}`: {said}")) && e.contains(&at(&text, key)),
                "{bad}: {e}"
            );
            // Without the stray key the same variant is accepted.
            let fine = bad.replace(&format!(", {stray} = 0.01"), "");
            let fine = fine
                .replace(&format!(", {stray} = 0.5"), "")
                .replace(", steps = [1, 2]", "");
            parse(&with_agents(&format!("[[runs]]\n{fine}\n"))).unwrap();
        }
    }

    #[test]
    fn population_channel_and_averaging_per_run() {
        use crate::{ChangeKind, Channel, ExtraDelay, Loss};
        let file = parse(&with_agents(
            "[defaults]\nsteps = 1000\nchannel = { loss = { model = \"independent\", p = 0.1 } }\n\
             [[runs]]\nname = \"churn\"\npopulation = { leave = [{ step = 500, agents = [1, 2] }], join = [{ step = 700, agents = [3] }] }\n\
             averaging = { kind = \"window\", steps = 200 }\n\
             [[runs]]\nname = \"random\"\npopulation = { random = { initial = 40, arrival_rate = 0.05, mean_lifetime = 300.0, cap = 60, seed = 2 } }\n\
             channel = { loss = { model = \"gilbert_elliott\", good_to_bad = 0.1, bad_to_good = 0.3, loss_good = 0.0, loss_bad = 0.5 }, extra_delay = { model = \"uniform\", max = 3 } }\n\
             averaging = { kind = \"exponential\", weight = 0.01 }\n",
        ))
        .unwrap();
        let churn = &file.runs[0].config;
        assert_eq!(churn.population.absent_at_start, vec![3]);
        assert_eq!(churn.population.changes.len(), 3);
        assert!(
            churn
                .population
                .changes
                .iter()
                .any(|c| c.agent == 3 && c.kind == ChangeKind::Join && c.step == 700)
        );
        assert_eq!(churn.channel.loss, Loss::Independent { p: 0.1 });
        assert_eq!(churn.averaging, Averaging::Window { steps: 200 });
        let random = &file.runs[1].config;
        assert!(random.population.changes.is_empty(), "drawn when the run starts");
        let drawn = random.population.drawn(60, random.steps).unwrap();
        assert_eq!(drawn.absent_at_start, (40..60).collect::<Vec<_>>());
        assert!(!drawn.changes.is_empty());
        assert_eq!(random.channel.extra_delay, ExtraDelay::Uniform { max: 3 });
        assert_eq!(random.averaging, Averaging::Exponential { weight: 0.01 });
        let plain = parse(&with_agents("")).unwrap();
        assert_eq!(plain.runs[0].config.channel, Channel::default());
        assert_eq!(plain.runs[0].config.averaging, Averaging::Full);
    }

    #[test]
    fn population_channel_and_averaging_errors_name_the_key() {
        let e = err(&with_agents(
            "[[runs]]\npopulation = { leave = [{ step = 5, agents = [60] }] }\n",
        ));
        assert_eq!(
            e,
            "runs[0].population.leave[0].agents[0] = 60 is out of range: expected an agent index in 0..60"
        );
        // Named by the key as written, in [defaults] too; input errors get the run's path.
        let e = err(&with_agents(
            "[defaults]\npopulation = { join = [{ step = 1, agents = [0] }, { step = 5, agents = [3, 61] }] }\n[[runs]]\n",
        ));
        assert_eq!(
            e,
            "defaults.population.join[1].agents[1] = 61 is out of range: expected an agent index in 0..60"
        );
        let e = err(&with_agents(
            "[[runs]]\n[[runs]]\nname = \"b\"\nchannel = { extra_delay = { model = \"per_agent\", steps = [1] } }\n",
        ));
        assert!(
            e.starts_with("runs[1].channel.extra_delay.steps: 1 values given"),
            "{e}"
        );
        let e = err(&with_agents(
            "[defaults]\nchannel = { loss = { model = \"independent\", p = 2 } }\n",
        ));
        assert_eq!(
            e,
            "defaults.channel.loss.p = 2 is out of range: expected a probability in [0, 1]"
        );
        let e = err(&with_agents("[[runs]]\naveraging = { kind = \"window\", steps = 0 }\n"));
        assert!(e.starts_with("runs[0].averaging.steps = 0 is out of range"), "{e}");
        let e = err(&with_agents(
            "[[runs]]\npopulation = { random = { initial = 10, arrival_rate = 0.1, mean_lifetime = 5.0, cap = 70 } }\n",
        ));
        assert!(
            e.starts_with("runs[0].population.random.cap = 70 is out of range"),
            "{e}"
        );
        for bad in [
            "population = { leave = [{ step = 5, agent = [1] }] }",
            "channel = { loss = { model = \"burst\" } }",
            "channel = { lose = { model = \"independent\", p = 0.1 } }",
            "averaging = { kind = \"window\", step = 5 }",
        ] {
            let text = with_agents(&format!("[[runs]]\n{bad}\n"));
            let e = err(&text);
            let key = bad.split(' ').next().unwrap();
            assert!(e.contains(&at(&text, key)), "{bad}: {e}");
        }
    }

    #[test]
    fn a_sweep_table_keeps_the_grid_in_file_order() {
        let f = parse(&with_agents(
            "[defaults]\nsteps = 100\nalgorithm = \"stochastic\"\n\
             [sweep]\nseeds = 3\ngrid = { threshold = [1.0, 0.98], delay = [1, 2], algorithm = [\"d-aimd\", \"s-aimd\"] }\n",
        ))
        .unwrap();
        let spec = f.sweep.as_ref().unwrap();
        assert_eq!(spec.columns, ["threshold", "delay", "algorithm"]);
        assert_eq!(spec.seeds, Some(vec![0, 1, 2]));
        assert_eq!(f.runs.len(), 1);
        assert_eq!(f.runs[0].name, "sweep");
        let sweep = spec.build(f.scenario.clone(), f.runs[0].config.clone()).unwrap();
        assert_eq!(sweep.len(), 2 * 2 * 2 * 3);
        assert_eq!(sweep.config(0).algorithm, Algorithm::Deterministic);
        assert_eq!(sweep.config(3).algorithm, Algorithm::Stochastic);
        assert_eq!((sweep.config(6).delay, sweep.config(6).steps), (2, 100));

        let f = parse(&with_agents(
            "[sweep]\nseeds = [4, 9]\npoints = [{ loss_rate = 0.1, delay = 2 }, { delay = 3, loss_rate = 0 }]\n",
        ))
        .unwrap();
        let spec = f.sweep.unwrap();
        assert!(spec.is_points);
        assert_eq!(spec.columns, ["loss_rate", "delay"]);
        assert_eq!(spec.values[1], [SweepValue::Int(0), SweepValue::Int(3)]);
    }

    #[test]
    fn sweep_tables_are_checked_like_runs() {
        let e = err(&with_agents("[[runs]]\n[sweep]\nseeds = 2\n"));
        assert!(e.starts_with("sweep: a file with [sweep] has no [[runs]]"), "{e}");
        let e = err(&with_agents("[sweep]\n"));
        assert!(e.contains("nothing to sweep"), "{e}");
        let e = err(&with_agents("[sweep]\ngrid = { threshold = [1.0, 2.0] }\n"));
        assert!(
            e.starts_with("sweep run 1 (threshold = 2): resources[0].threshold = 2 is out of range"),
            "{e}"
        );
        let e = err(&with_agents("[sweep]\npoints = [{ delay = 1 }, { seed = 2 }]\n"));
        assert!(e.starts_with("sweep.points[1]: sets no delay"), "{e}");
        let text = with_agents("[sweep]\ngird = { delay = [1] }\n");
        let e = err(&text);
        assert!(
            e.contains("unknown field `gird`") && e.contains(&at(&text, "gird")),
            "{e}"
        );
        let e = err(&with_agents("[sweep]\nseeds = []\n"));
        assert!(e.starts_with("sweep.seeds = 0 seeds is out of range"), "{e}");
        // Sizes named by what was written, checked before anything of that size is made.
        let e = err(&with_agents("[sweep]\nseeds = 1000000000000\n"));
        assert!(
            e.starts_with("sweep.seeds = 1000000000000 is out of range: expected a count of at most 10000000"),
            "{e}"
        );
        let e = err(&with_agents(
            "[sweep]\nseeds = 5000000\ngrid = { delay = [1, 2], threshold = [1.0, 0.9] }\n",
        ));
        assert!(
            e.starts_with(
                "sweep = 20000000 runs (2 delay x 2 threshold x 5000000 seed) is out of range: expected at most \
                 10000000 runs"
            ),
            "{e}"
        );
    }
}
