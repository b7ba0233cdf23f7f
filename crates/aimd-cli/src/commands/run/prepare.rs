//! The scenario file of `run` loaded and its runs prepared with the command line's
//! overrides; in a sharded job every rank agrees on both before any goes on.

use super::args::RunArgs;
use crate::cluster::{self, Cluster, MAX_CONIC_AGENTS};
use crate::failure::Failure;
use crate::load::{load, load_span};
use aimd_core::{NamedRun, OptimumMethod, ScenarioFile, Simulation};
use std::path::Path;

/// Loads the scenario file and prepares its runs; in a sharded job every rank must have
/// read the same file with the same arguments, and all go on only if all did.
pub(super) fn load_runs(
    args: &RunArgs,
    cluster: Option<&Cluster>,
) -> Result<(ScenarioFile, Vec<(NamedRun, Simulation)>), Failure> {
    let loaded = load_for(&args.scenario, args, cluster).and_then(|file| {
        let prepared = prepare(&file, args, cluster)?;
        if cluster.is_some() {
            if file.sweep.is_some() {
                return Err(Failure::Input(
                    "aimd-mpi runs [[runs]], not a [sweep]: run sweeps with aimd-cli".into(),
                ));
            }
            let configs: Vec<NamedRun> = prepared.iter().map(|(r, _)| r.clone()).collect();
            check_conic_size(&file, &configs)?;
        }
        Ok((file, prepared))
    });
    match cluster {
        None => loaded,
        Some(c) => {
            // The scenario's text is part of the agreement: every rank must read the same.
            let text = std::fs::read(&args.scenario).unwrap_or_default();
            c.agree(
                "reading the scenario",
                loaded,
                cluster::fingerprint(&[&text, &args.argv.to_le_bytes()]),
            )
        }
    }
}

/// The scenario as a rank of a sharded job needs it: holding its own agents' costs only
/// (drawn or read for them alone) when every run can do
/// with them, which is when each run's optimum is off or the separable price search (solved
/// distributed, also when it is re-solved for the participants as agents come and go);
/// otherwise (the conic or dual method, a sweep, standard input) every agent's.
fn load_for(path: &Path, args: &RunArgs, cluster: Option<&Cluster>) -> Result<ScenarioFile, Failure> {
    let Some(c) = cluster.filter(|_| path.as_os_str() != "-") else {
        return load(path);
    };
    let span = |n: usize| c.agents(n);
    let file = load_span(path, Some(&span))?;
    let separable = file.scenario.agents().cost().as_separable().is_some();
    let suffices = file.sweep.is_none()
        && file.runs.iter().all(|r| {
            let method = if args.no_optimum { None } else { r.config.optimum };
            match method {
                None => true,
                Some(OptimumMethod::Auto | OptimumMethod::Separable) => separable,
                Some(_) => false,
            }
        });
    if suffices { Ok(file) } else { load(path) }
}

/// The runs of a file with the command line's overrides, each checked by the core.
pub(crate) fn prepare(
    file: &ScenarioFile,
    args: &RunArgs,
    cluster: Option<&Cluster>,
) -> Result<Vec<(NamedRun, Simulation)>, Failure> {
    file.runs
        .iter()
        .map(|run| {
            let mut c = run.config.clone();
            if let Some(s) = args.steps {
                c.steps = s;
            }
            if let Some(s) = args.seed {
                c.seed = s;
            }
            if args.threads.is_some() {
                c.threads = args.threads();
            }
            if args.no_optimum {
                c.optimum = None;
            }
            let sim = match cluster {
                None => Simulation::new(file.scenario.clone(), c.clone()),
                Some(cl) => Simulation::new_shard(file.scenario.clone(), c.clone(), cl.shard(file.scenario.n_agents())),
            };
            let sim = sim.map_err(|e| {
                let e = e.renamed(|name| match name {
                    "steps" | "threads" | "seed" => format!("--{name}"),
                    "agents" => "agents".to_string(),
                    other => format!("runs[{}].{other}", run.name),
                });
                Failure::from_core(e)
            })?;
            let run = NamedRun {
                name: run.name.clone(),
                config: c,
            };
            Ok((run, sim))
        })
        .collect()
}

/// A sharded job solves a conic optimum whole on every rank: refused past a size.
fn check_conic_size(file: &ScenarioFile, configs: &[NamedRun]) -> Result<(), Failure> {
    let n = file.scenario.n_agents();
    let conic = |m: OptimumMethod| {
        m == OptimumMethod::Clarabel
            || (m == OptimumMethod::Auto && file.scenario.agents().cost().as_separable().is_none())
    };
    match configs.iter().find(|r| r.config.optimum.is_some_and(conic)) {
        Some(r) if n > MAX_CONIC_AGENTS => Err(Failure::Input(format!(
            "runs[{}].optimum: the conic method (clarabel) is solved whole on every rank, which aimd-mpi allows \
             up to {MAX_CONIC_AGENTS} agents, not {n}: use optimum = \"separable\" for separable costs, or \
             optimum = false (or --no-optimum)",
            r.name
        ))),
        _ => Ok(()),
    }
}
