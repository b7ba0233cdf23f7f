//! `aimd-cli validate`: everything `run` would check, and what it would run.

use super::run::{RunArgs, prepare};
use crate::failure::Failure;
use crate::format::Format;
use crate::load::{load, shown};
use clap::Args;
use std::path::{Path, PathBuf};

// The subcommand's help is the doc comment of `Command::Validate`.
#[derive(Args, Debug)]
pub(crate) struct ValidateArgs {
    /// The scenario file (TOML), or `-` for standard input (as `init -` writes it).
    pub(crate) scenario: PathBuf,
    /// Memory a run may take, as for `run` [default: the memory available on this machine].
    #[arg(long, value_name = "SIZE")]
    pub(crate) max_memory: Option<String>,
}

/// Carries out `validate` on the scenario file at `path`: loads it, prepares its runs as
/// `run` would, and says what it would run.
pub(crate) fn validate(path: &Path) -> Result<(), Failure> {
    let file = load(path)?;
    let args = RunArgs {
        scenario: path.to_path_buf(),
        out: None,
        steps: None,
        seed: None,
        threads: None,
        no_optimum: false,
        format: Format::Csv,
        json: false,
        quiet: true,
        max_memory: None,
        argv: 0,
    };
    prepare(&file, &args, None)?;
    let s = &file.scenario;
    println!(
        "{}: ok: {} agents ({} costs), {} resources ({})",
        shown(path),
        s.n_agents(),
        s.agents().cost().kind(),
        s.n_resources(),
        s.resources()
            .iter()
            .map(|r| r.name.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    );
    if let Some(spec) = &file.sweep {
        let sweep = spec
            .build(file.scenario.clone(), file.runs[0].config.clone())
            .map_err(Failure::from_core)?;
        println!(
            "  sweep: {} runs over {} of [defaults]",
            sweep.len(),
            sweep
                .columns()
                .iter()
                .map(|(n, _)| n.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    for run in &file.runs {
        let c = &run.config;
        println!(
            "  run {:?}: {}, {} steps, seed {}, delay {}, record every {}, trace {:?}, optimum {}",
            run.name,
            c.algorithm,
            c.steps,
            c.seed,
            c.delay,
            c.record_every,
            c.trace,
            c.optimum
                .map_or("off".to_string(), |m| format!("{m:?}").to_ascii_lowercase())
        );
    }
    Ok(())
}
