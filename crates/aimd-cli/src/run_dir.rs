//! One run's results directory: its tables and `summary.json`, all written to temporary
//! files first and then put in place of the earlier results, the summary last.

use crate::format::Format;
use crate::output::{self, AgentPart};
#[cfg(feature = "parquet")]
use crate::parquet_out;
use crate::staged::{self, Staged};
use crate::summary;
use aimd_core::{NamedRun, RunResult, ScenarioFile, Trace};
use std::borrow::Cow;
use std::path::Path;

/// What of a run's results arrives while they are written: the traces (`(traces, how
/// many)`, in order) and the final state (`agents`, parts in agent order: one
/// [`AgentPart::whole`], or a sharded run's parts as they arrive), and, for the summary's
/// predicted events, the totals of `aimd_core::caveat_counts` over all agents when the
/// result's optimum holds only a part of `x*` (`None`: counted from it).
pub(crate) struct Tables<'a, 'p> {
    pub traces: (&'p mut dyn Iterator<Item = Cow<'a, Trace>>, usize),
    pub agents: &'p mut dyn Iterator<Item = AgentPart<'a>>,
    pub caveats: Option<&'p [[u64; 2]]>,
}

/// The tables of a results directory, in either format.
const TABLES: [&str; 3] = ["agents", "timeseries", "traces"];

/// Writes the results of run `run` (its traces and final state from `tables`) to `dir`.
/// Every file is complete on disk before any of the earlier results is touched: an error
/// while writing (a full disk, a file-size limit) or a second signal leaves them as they
/// were (docs/cli.md, "Guarantees"). Errors name the file.
pub(crate) fn write_run(
    dir: &Path,
    scenario_path: &Path,
    file: &ScenarioFile,
    run: &NamedRun,
    r: &RunResult,
    format: Format,
    tables: Tables<'_, '_>,
) -> std::io::Result<()> {
    let Tables {
        traces: (traces, n_traces),
        agents: parts,
        caveats,
    } = tables;
    let file_of = |name: &str| dir.join(format!("{name}.{}", format.ext()));
    let mut staged: Vec<Staged> = Vec::with_capacity(3);
    match format {
        Format::Csv => {
            if n_traces > 0 {
                staged.push(staged::stage(&file_of("traces"), |w| {
                    output::write_traces(w, &r.resources, traces)
                })?);
            }
            staged.push(staged::stage(&file_of("agents"), |w| {
                output::write_agents(w, r.n_agents, &r.resources, parts)
            })?);
            staged.push(staged::stage(&file_of("timeseries"), |w| {
                output::write_timeseries(w, r)
            })?);
        }
        #[cfg(not(feature = "parquet"))]
        Format::Parquet => return Err(crate::format::not_built(format)),
        #[cfg(feature = "parquet")]
        Format::Parquet => {
            if n_traces > 0 {
                // Every trace holds the run's steps, 0 to the last carried out.
                let held = r.traces.first().map(|t| t.len(r.resources.len()));
                let shape = (n_traces, held.unwrap_or(r.steps as usize + 1));
                staged.push(staged::stage(&file_of("traces"), |w| {
                    parquet_out::write_traces(w, &r.resources, shape, traces)
                })?);
            }
            staged.push(staged::stage(&file_of("agents"), |w| {
                parquet_out::write_agents(w, r.n_agents, &r.resources, parts)
            })?);
            staged.push(staged::stage(&file_of("timeseries"), |w| {
                parquet_out::write_timeseries(w, r)
            })?);
        }
    }
    let summary = summary::Summary::new(scenario_path, &file.agents, &file.scenario, run, r, caveats);
    let summary = staged::stage(&dir.join("summary.json"), |w| {
        serde_json::to_writer_pretty(&mut *w, &summary)?;
        w.write_all(b"\n")
    })?;
    // The earlier results' tables of either format that the new ones do not replace.
    let written: Vec<String> = TABLES
        .iter()
        .filter(|t| **t != "traces" || n_traces > 0)
        .map(|t| format!("{t}.{}", format.ext()))
        .collect();
    let stale: Vec<String> = TABLES
        .iter()
        .flat_map(|t| [format!("{t}.csv"), format!("{t}.parquet")])
        .filter(|t| !written.contains(t))
        .collect();
    staged::replace_results(dir, "summary.json", &stale, staged, summary)
}
