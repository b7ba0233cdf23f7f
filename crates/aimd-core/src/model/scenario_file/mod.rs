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

use crate::error::{AimdError, Result};
use crate::limits::bounded::{max_scenario_bytes, read_text};
use crate::model::config::RunConfig;
use crate::model::resource::Resource;
use crate::model::scenario::Scenario;
use crate::model::sweep::SweepSpec;
use std::path::{Path, PathBuf};
use std::sync::Arc;

mod example;
mod raw;
mod runs;
#[cfg(test)]
mod tests;

pub use example::example_scenario;
use raw::*;
pub use runs::RawPopulation;
use runs::{FileWide, RawRun, resolve};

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
        Self::from_path_span(path, None)
    }

    /// [`from_path`](Self::from_path) holding the costs of a span of the agents only (one
    /// rank of a sharded run): `span(n)` gives the global agents to keep of the file's
    /// `n`. Tourist costs are drawn for the span alone (the same draws,
    /// [`Tourist::costs_span`](crate::Tourist::costs_span)); a terms CSV is streamed and
    /// only the span's terms kept ([`read_terms_csv_span`](crate::read_terms_csv_span)). Separable costs only (both
    /// sources are).
    pub fn from_path_span(path: &Path, span: Option<&dyn Fn(usize) -> std::ops::Range<usize>>) -> Result<ScenarioFile> {
        // Bounded, so that a file that never ends fails fast.
        let text = read_text(path, max_scenario_bytes())?;
        let base = match path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p,
            _ => Path::new("."),
        };
        Self::parse(&text, base, &path.display().to_string(), span)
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
        span: Option<&dyn Fn(usize) -> std::ops::Range<usize>>,
    ) -> Result<ScenarioFile> {
        let raw: RawFile = toml::from_str(text).map_err(|e| AimdError::input(origin, e.to_string().trim_end()))?;
        let (agents, source) = raw.agents.load(base_dir, span, raw.resources.len())?;
        let resources: Vec<Resource> = raw.resources.into_iter().map(RawResource::into_resource).collect();
        let scenario = Arc::new(Scenario::new(resources, agents)?);
        let mut runs = Vec::new();
        let file = FileWide {
            capacity: raw.capacity.as_ref(),
            base_dir,
        };
        if raw.runs.is_empty() {
            runs.push(resolve(
                &RawRun::default(),
                &raw.defaults,
                "defaults",
                &scenario,
                &file,
            )?);
        } else {
            if raw.defaults.name.is_some() {
                return Err(AimdError::parameter(
                    "defaults.name",
                    format!("{:?}", raw.defaults.name.unwrap_or_default()),
                    "no name in [defaults]: give each [[runs]] table its own name",
                ));
            }
            for (i, run) in raw.runs.iter().enumerate() {
                runs.push(resolve(run, &raw.defaults, &format!("runs[{i}]"), &scenario, &file)?);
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
