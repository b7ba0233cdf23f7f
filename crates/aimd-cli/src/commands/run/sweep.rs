//! `aimd-cli run` on a file with a `[sweep]` table: every run of the sweep in parallel, one
//! table (`sweep.csv` or `sweep.parquet`) and a `sweep.json` summary in the output directory.

use super::args::RunArgs;
use super::optimum::solve_reported;
use crate::failure::Failure;
use crate::format::Format;
use crate::load::shown;
use crate::out_dir::create_out_dir;
use crate::output;
#[cfg(feature = "parquet")]
use crate::parquet_out;
use crate::progress::{Mode, SweepProgress};
use crate::signals;
use crate::staged;
use crate::summary::{self, OptimumSummary};
use aimd_core::{ColumnKind, RunConfig, ScenarioFile, SweepResult, SweepSpec};
use serde::Serialize;
use std::path::Path;
use std::sync::Arc;

/// `sweep.json`.
#[derive(Serialize)]
struct SweepSummary<'a> {
    scenario: String,
    /// Runs the sweep has.
    runs: usize,
    /// Runs carried out (fewer when interrupted).
    runs_done: usize,
    complete: bool,
    /// The swept settings and their types, in table order.
    settings: Vec<SettingSummary<'a>>,
    /// The table's file name.
    table: String,
    rows: usize,
    agents: usize,
    resources: &'a [String],
    optimum: Option<OptimumSummary>,
    wall_seconds: f64,
    /// Wall seconds per run: the sweep's time over its runs.
    seconds_per_run: f64,
    threads: usize,
    aimd_version: &'static str,
}

#[derive(Serialize)]
struct SettingSummary<'a> {
    name: &'a str,
    /// The table's column (`threshold_set` for `threshold`, which the table also records).
    column: &'a str,
    kind: ColumnKind,
}

/// Applies the command line's overrides to the base run and carries out the sweep.
pub(super) fn run_sweep(
    args: &RunArgs,
    file: &ScenarioFile,
    spec: &SweepSpec,
    base: RunConfig,
    out_dir: &Path,
) -> Result<(), Failure> {
    let threads = args.threads().unwrap_or_else(rayon::current_num_threads);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Failure::Run(format!("cannot start {threads} worker threads: {e}")))?;
    let sweep = spec.build(file.scenario.clone(), base).map_err(Failure::from_core)?;
    let m = file.scenario.n_resources();
    check_memory(&sweep, m)?;
    create_out_dir(out_dir)?;
    // What a sweep killed while writing left behind.
    staged::remove_stale_temporaries(out_dir);
    let say = |msg: &str| {
        if !args.quiet {
            eprintln!("{msg}");
        }
    };
    say(&format!(
        "{}: {} agents, {} resources, sweep of {} runs over {} on {} threads -> {}",
        shown(&args.scenario),
        file.scenario.n_agents(),
        m,
        sweep.len(),
        sweep
            .columns()
            .iter()
            .map(|(n, _)| n.as_str())
            .collect::<Vec<_>>()
            .join(", "),
        threads,
        out_dir.display()
    ));
    let method = (0..sweep.len()).find_map(|r| sweep.config(r).optimum);
    let sweep = match method {
        Some(method) => {
            say(&format!(
                "computing the reference optimum once for every run ({})...",
                summary::method_name(method)
            ));
            let o = solve_reported(file, method, &say, true, None)?;
            sweep.with_optimum(Arc::new(o))
        }
        None => sweep,
    };
    if signals::interrupted() {
        return Err(Failure::Interrupted);
    }
    let monitor = SweepProgress::new(sweep.len(), Mode::pick(args.quiet));
    let result = pool.install(|| sweep.run(&monitor));
    monitor.finish();
    let result = result.map_err(Failure::from_core)?;
    let table_name = format!("sweep.{}", args.format.ext());
    let rows = write_sweep(out_dir, &table_name, args, file, &result, threads)?;
    report(args, &out_dir.join(&table_name), out_dir, &result, rows, threads);
    if !result.complete {
        eprintln!(
            "sweep interrupted after {} of {} runs: the table holds them, sweep.json says \"complete\": false",
            result.runs.len(),
            result.total_runs
        );
        return Err(Failure::Interrupted);
    }
    Ok(())
}

/// The records of every run are kept until the table is written: the same memory limit as
/// every other input-sized allocation (--max-memory).
fn check_memory(sweep: &aimd_core::Sweep, m: usize) -> Result<(), Failure> {
    let records = |r: usize| {
        let c = sweep.config(r);
        u128::from(c.steps / c.record_every.max(1)) + 2
    };
    let bytes: u128 = (0..sweep.len())
        .map(|r| records(r).saturating_mul(m as u128 * 14 * 8 + 150).saturating_mul(2))
        .fold(0u128, u128::saturating_add);
    // Named by what sets the size: the runs (the grid and the seeds) and their records.
    let most = (0..sweep.len()).map(records).max().unwrap_or(0);
    let value = format!(
        "{} runs over {}, each keeping up to {most} records (steps / record_every)",
        sweep.len(),
        sweep
            .columns()
            .iter()
            .map(|(n, _)| n.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    );
    aimd_core::memory::check("sweep", value, bytes).map_err(Failure::from_core)
}

/// The sweep's result on stdout: a JSON document with --json, else one line (none with --quiet).
fn report(args: &RunArgs, table: &Path, out_dir: &Path, result: &SweepResult, rows: usize, threads: usize) {
    let per_run = result.wall_seconds / result.runs.len().max(1) as f64;
    if args.json {
        let doc = serde_json::json!({
            "sweep": {
                "runs": result.total_runs,
                "runs_done": result.runs.len(),
                "complete": result.complete,
                "rows": rows,
                "table": table.display().to_string(),
                "summary": out_dir.join("sweep.json").display().to_string(),
                "wall_seconds": result.wall_seconds,
                "seconds_per_run": per_run,
            }
        });
        println!("{}", serde_json::to_string_pretty(&doc).unwrap_or_default());
    } else if !args.quiet {
        println!(
            "sweep: {} of {} runs in {:.3} s ({:.3} ms per run, {} threads), {} rows -> {}",
            result.runs.len(),
            result.total_runs,
            result.wall_seconds,
            per_run * 1e3,
            threads,
            rows,
            table.display()
        );
    }
}

/// Writes the table then `sweep.json` (last: its presence means the table is complete), both
/// complete on disk before the earlier sweep's files are replaced; returns the table's
/// number of rows.
fn write_sweep(
    dir: &Path,
    table_name: &str,
    args: &RunArgs,
    file: &ScenarioFile,
    result: &SweepResult,
    threads: usize,
) -> Result<usize, Failure> {
    let table = result.table();
    let path = dir.join(table_name);
    // Errors name the file (and an earlier sweep's files in `dir` are as they were).
    let fail = |e: std::io::Error| Failure::Run(format!("cannot write the sweep: {e}"));
    let staged = match args.format {
        Format::Csv => staged::stage(&path, |w| output::write_sweep(w, &table, &result.resources)),
        #[cfg(feature = "parquet")]
        Format::Parquet => staged::stage(&path, |w| parquet_out::write_sweep(w, &table, &result.resources)),
        #[cfg(not(feature = "parquet"))]
        Format::Parquet => Err(crate::format::not_built(args.format)),
    }
    .map_err(fail)?;
    let summary = SweepSummary {
        scenario: shown(&args.scenario),
        runs: result.total_runs,
        runs_done: result.runs.len(),
        complete: result.complete,
        settings: result
            .columns
            .iter()
            .zip(&table.columns)
            .map(|((name, kind), (column, _))| SettingSummary {
                name,
                column,
                kind: *kind,
            })
            .collect(),
        table: table_name.to_string(),
        rows: table.run.len(),
        agents: file.scenario.n_agents(),
        resources: &result.resources,
        optimum: result
            .optimum
            .as_ref()
            .map(|o| OptimumSummary::new(o, result.runs.first().and_then(|r| r.optimum_cost))),
        wall_seconds: result.wall_seconds,
        seconds_per_run: result.wall_seconds / result.runs.len().max(1) as f64,
        threads,
        aimd_version: env!("CARGO_PKG_VERSION"),
    };
    let summary = staged::stage(&dir.join("sweep.json"), |w| {
        serde_json::to_writer_pretty(&mut *w, &summary)?;
        w.write_all(b"\n")
    })
    .map_err(fail)?;
    // The earlier sweep's table of the other format goes too: sweep.json describes one table.
    let stale: Vec<String> = ["sweep.csv", "sweep.parquet"]
        .iter()
        .filter(|t| **t != table_name)
        .map(|t| t.to_string())
        .collect();
    staged::replace_results(dir, "sweep.json", &stale, vec![staged], summary).map_err(fail)?;
    Ok(table.run.len())
}
