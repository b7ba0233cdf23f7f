//! `aimd-cli optimum`: the reference optimum alone, its prices per resource and the events
//! each run of the file is predicted to send.

use crate::failure::Failure;
use crate::load::{load, shown};
use crate::{output, staged, summary};
use aimd_core::optimum::solve;
use aimd_core::{OptimumMethod, ScenarioFile};
use clap::{Args, ValueEnum};
use std::path::{Path, PathBuf};

// The subcommand's help is the doc comment of `Command::Optimum`.
#[derive(Args, Debug)]
pub(crate) struct OptimumArgs {
    /// The scenario file (TOML).
    scenario: PathBuf,
    /// Solution method.
    #[arg(long, value_enum, default_value_t = Method::Auto)]
    method: Method,
    /// Write x* to this CSV (agent,resource,optimum).
    #[arg(long, short)]
    out: Option<PathBuf>,
    /// Print the optimum as JSON (every field of the solver's result but x*, and each run's
    /// predicted events) instead of text.
    #[arg(long)]
    json: bool,
}

/// The methods `--method` names.
#[derive(Copy, Clone, Debug, ValueEnum)]
enum Method {
    /// Separable price search for separable costs, dual decomposition (clarabel if it does not certify) for coupled quadratics.
    Auto,
    /// Conic program solved by clarabel.
    Clarabel,
    /// Exact separable price search.
    Separable,
    /// Dual decomposition over agents (coupled quadratic costs).
    Dual,
}

impl From<Method> for OptimumMethod {
    fn from(m: Method) -> Self {
        match m {
            Method::Auto => OptimumMethod::Auto,
            Method::Clarabel => OptimumMethod::Clarabel,
            Method::Separable => OptimumMethod::Separable,
            Method::Dual => OptimumMethod::Dual,
        }
    }
}

/// Carries out `optimum`: solves, writes `x*` with `--out`, prints the answer.
pub(crate) fn optimum(args: &OptimumArgs) -> Result<(), Failure> {
    let (path, out) = (args.scenario.as_path(), args.out.as_deref());
    let file = load(path)?;
    let o = solve(&file.scenario, args.method.into()).map_err(Failure::from_core)?;
    if let Some(out) = out {
        // The error names the file.
        staged::write_atomic(out, |w| output::write_optimum(w, &file.scenario, &o))
            .map_err(|e| Failure::Run(format!("cannot write {e}")))?;
    }
    if args.json {
        return optimum_json(path, &file, &o, out);
    }
    println!(
        "optimum of {} ({} agents): method {}, {} iterations, {:.3} s",
        shown(path),
        file.scenario.n_agents(),
        o.method.name(),
        o.iterations,
        o.seconds
    );
    println!("objective {}", o.objective);
    println!(
        "status {} (success {}): KKT residuals {}",
        o.status.name(),
        o.success(),
        o.kkt.summary()
    );
    if let Some(w) = &o.warning {
        println!("warning: {w}");
    }
    println!("{:<14} {:>14} {:>24} {:>24}", "resource", "capacity", "price", "sum x*");
    let n = file.scenario.n_agents();
    for (j, r) in file.scenario.resources().iter().enumerate() {
        let sum: f64 = o.x[j * n..(j + 1) * n].iter().sum();
        println!("{:<14} {:>14} {:>24} {:>24}", r.name, r.capacity, o.prices[j], sum);
    }
    print_predicted_events(&file, &o);
    if let Some(out) = out {
        println!("x* written to {}", out.display());
    }
    Ok(())
}

/// `optimum --json`: the core's optimum as serde writes it (so every field it gains shows
/// up here), less `x` (n*m numbers: use `--out`), with the scenario's resources beside it.
fn optimum_json(path: &Path, file: &ScenarioFile, o: &aimd_core::Optimum, out: Option<&Path>) -> Result<(), Failure> {
    let mut optimum = serde_json::to_value(o).map_err(|e| Failure::Run(format!("cannot encode the optimum: {e}")))?;
    if let Some(map) = optimum.as_object_mut() {
        map.remove("x");
        map.insert("success".into(), serde_json::Value::Bool(o.success()));
    }
    let n = file.scenario.n_agents();
    let resources: Vec<serde_json::Value> = file
        .scenario
        .resources()
        .iter()
        .enumerate()
        .map(|(j, r)| {
            let sum: f64 = o.x[j * n..(j + 1) * n].iter().sum();
            serde_json::json!({
                "name": r.name,
                "capacity": r.capacity,
                "price": o.prices[j].is_finite().then_some(o.prices[j]),
                "sum_x": sum.is_finite().then_some(sum),
            })
        })
        .collect();
    // The event-rate law for every run, as the text output and summary.json give it.
    let predicted: Vec<serde_json::Value> = file
        .runs
        .iter()
        .map(|run| {
            let steps = run.config.steps;
            match summary::PredictionSummary::new(&file.scenario, &run.config, steps, Some(o)) {
                Some(p) => serde_json::json!({"run": run.name, "steps": steps, "prediction": p}),
                None => {
                    let why = aimd_core::predict_events(&file.scenario, &run.config, Some(o))
                        .err()
                        .map_or_else(|| "no prediction".to_string(), |e| e.to_string());
                    serde_json::json!({"run": run.name, "steps": steps, "error": why})
                }
            }
        })
        .collect();
    let doc = serde_json::json!({
        "scenario": shown(path),
        "agents": n,
        "resources": resources,
        "optimum": optimum,
        "predicted_events": predicted,
        "x_file": out.map(|p| p.display().to_string()),
    });
    let text =
        serde_json::to_string_pretty(&doc).map_err(|e| Failure::Run(format!("cannot encode the optimum: {e}")))?;
    println!("{text}");
    Ok(())
}

/// The event-rate law for every run of the file (`docs/events.md`): per resource the
/// predicted fraction of steps with an event and the events of the run's steps.
fn print_predicted_events(file: &ScenarioFile, o: &aimd_core::Optimum) {
    println!("predicted events (docs/events.md):");
    for run in &file.runs {
        match aimd_core::predict_events(&file.scenario, &run.config, Some(o)) {
            Ok(p) => {
                let per: Vec<String> = file
                    .scenario
                    .resources()
                    .iter()
                    .zip(p.rate.iter().zip(&p.events))
                    .map(|(r, (rate, events))| format!("{} {events:.0} (rate {rate:.4})", r.name))
                    .collect();
                println!(
                    "  run {:?} ({}, {} steps, {} law): {}; {:.4} bits per step",
                    run.name,
                    run.config.algorithm,
                    run.config.steps,
                    p.law.name(),
                    per.join(", "),
                    p.bits_per_step
                );
                for c in &p.caveats {
                    println!("    caveat: {c}");
                }
            }
            Err(e) => println!("  run {:?}: no prediction: {e}", run.name),
        }
    }
}
