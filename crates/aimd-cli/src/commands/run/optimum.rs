//! The reference optimum of a run or a sweep, solved and reported.

use crate::failure::Failure;
use aimd_core::optimum::solve;
use aimd_core::{OptimumMethod, ScenarioFile};

/// Solves the reference optimum of `file` for a run or a sweep and reports it through `say`:
/// the one place a solver failure gets its `--no-optimum` hint and the answer's certificate is
/// shown. A rank of a sharded job solves it with the other ranks and keeps its own part of
/// `x*` (`optimum::solve_shard`).
pub(super) fn solve_reported(
    file: &ScenarioFile,
    method: OptimumMethod,
    say: &dyn Fn(&str),
    warn: bool,
    shard: Option<&aimd_core::Shard>,
) -> Result<aimd_core::Optimum, Failure> {
    let solved = match shard {
        None => solve(&file.scenario, method),
        Some(s) => aimd_core::optimum::solve_shard(&file.scenario, method, s),
    };
    let o = solved.map_err(|e| {
        let hint = " (use --no-optimum to run without the distance metrics)";
        match Failure::from_core(e) {
            Failure::Run(m) => Failure::Run(format!("{m}{hint}")),
            other => other,
        }
    })?;
    if let Some(w) = o.warning.as_ref().filter(|_| warn) {
        eprintln!("warning: optimum: {w}");
    }
    say(&format!(
        "optimum: {} ({}, largest KKT residual {:.1e}) in {:.3} s, {} iterations, objective {}, prices {}",
        o.method.name(),
        o.status.name(),
        o.kkt.max_violation(),
        o.seconds,
        o.iterations,
        o.objective,
        prices_text(file, &o.prices)
    ));
    Ok(o)
}

fn prices_text(file: &ScenarioFile, prices: &[f64]) -> String {
    file.scenario
        .resources()
        .iter()
        .zip(prices)
        .map(|(r, p)| format!("{} {p}", r.name))
        .collect::<Vec<_>>()
        .join(", ")
}
