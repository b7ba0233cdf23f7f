//! The runs of one `run` command, carried out one after the other and written.

use super::args::RunArgs;
use super::optimum::solve_reported;
use crate::cluster::{self, Cluster};
use crate::failure::{Failure, error_line};
use crate::load::shown;
use crate::output::AgentPart;
use crate::progress::{Mode, Progress};
use crate::run_dir::{Tables, write_run};
use crate::{signals, summary, table};
use aimd_core::{AimdError, NamedRun, OptimumMethod, RunResult, ScenarioFile, Simulation};
use std::borrow::Cow;
use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

/// The runs of one `run` command: what every stage of it needs to know.
pub(super) struct Job<'a> {
    pub(super) args: &'a RunArgs,
    pub(super) cluster: Option<&'a Cluster>,
    /// Whether this process reports and writes (always, unless a rank other than 0).
    pub(super) root: bool,
    pub(super) file: &'a ScenarioFile,
    pub(super) out_dir: &'a Path,
    /// How each run reports its progress.
    pub(super) mode: Mode,
}

impl Job<'_> {
    /// Every stage that can fail on one rank only ends with all ranks agreeing.
    pub(super) fn agreed<T>(&self, stage: &str, r: Result<T, Failure>) -> Result<T, Failure> {
        match self.cluster {
            None => r,
            Some(c) => c.agree(stage, r, 0),
        }
    }

    /// Whether a signal asked to stop (on any rank).
    pub(super) fn interrupted(&self) -> bool {
        match self.cluster {
            None => signals::interrupted(),
            Some(c) => c.any(signals::interrupted()),
        }
    }

    fn say(&self, msg: &str) {
        if !self.args.quiet {
            eprintln!("{msg}");
        }
    }

    /// The line that says what is about to run.
    pub(super) fn announce(&self, runs: usize) {
        let scenario = &self.file.scenario;
        self.say(&format!(
            "{}: {} agents, {} resources ({}), {} run(s) -> {}{}",
            shown(&self.args.scenario),
            scenario.n_agents(),
            scenario.n_resources(),
            scenario
                .resources()
                .iter()
                .map(|r| r.name.as_str())
                .collect::<Vec<_>>()
                .join(", "),
            runs,
            self.out_dir.display(),
            self.cluster
                .map_or(String::new(), |c| format!(", sharded over {} ranks", c.size))
        ));
    }

    /// One optimum per method, shared by every run that asks for it (in a sharded job every
    /// rank solves it: the same bits everywhere, and the records need it on every shard).
    pub(super) fn solve_optima(
        &self,
        configs: &[NamedRun],
    ) -> Result<HashMap<OptimumMethod, Arc<aimd_core::Optimum>>, Failure> {
        let mut optima = HashMap::new();
        for run in configs {
            let Some(method) = run.config.optimum else { continue };
            if optima.contains_key(&method) {
                continue;
            }
            self.say(&format!(
                "computing the reference optimum ({})...",
                summary::method_name(method)
            ));
            let shard = self.cluster.map(|c| c.shard(self.file.scenario.n_agents()));
            let o = solve_reported(self.file, method, &|m: &str| self.say(m), self.root, shard.as_ref());
            let o = self.agreed("solving the reference optimum", o)?;
            optima.insert(method, Arc::new(o));
            if self.interrupted() {
                return Err(Failure::Interrupted);
            }
        }
        Ok(optima)
    }

    /// Carries out one run and writes its results; a run that fails is reported and named
    /// in `failures`, a failure to write ends the command.
    pub(super) fn run_one(
        &self,
        run: &NamedRun,
        sim: Simulation,
        optima: &HashMap<OptimumMethod, Arc<aimd_core::Optimum>>,
        table: &mut table::Table,
        failures: &mut Vec<String>,
    ) -> Result<(), Failure> {
        let sim = match run.config.optimum.and_then(|m| optima.get(&m)) {
            Some(o) => sim.with_optimum(o.clone()),
            None => sim,
        };
        let started = Instant::now();
        let mut observer = Progress::new(&run.name, self.mode);
        let result = sim.run(&mut observer);
        observer.finish();
        let result = match self.cluster {
            None => result.map(|r| (r, None)),
            Some(c) => {
                // Errors inside the steps are agreed by the engine; one at the very end
                // (the final gradients) is not.
                let mut flag = [i64::from(result.is_err())];
                c.group.sum_i64(&mut flag);
                match result {
                    Ok(_) if flag[0] > 0 => Err(AimdError::input(
                        "shard",
                        "another rank's run failed; its error ends the run",
                    )),
                    Ok(r) => Ok(c.finish(r, &run.config.trace, &self.file.scenario)),
                    Err(e) => Err(e),
                }
                .map(|(r, layout)| (r, Some(layout)))
            }
        };
        let (result, layout) = match result {
            Ok(r) => r,
            Err(e) => {
                let who = self
                    .cluster
                    .map_or(String::new(), |c| format!("rank {} of {}: ", c.rank, c.size));
                error_line(&format!("error: {who}run {:?} failed: {e}", run.name));
                failures.push(run.name.clone());
                return Ok(());
            }
        };
        let dir = self.out_dir.join(&run.name);
        // The error names the file (and the earlier results in `dir` are as they were).
        let written = self
            .write(&dir, run, &result, layout.as_ref())
            .map_err(|e| Failure::Run(format!("cannot write the results of run {:?}: {e}", run.name)));
        self.agreed("writing the results", written)?;
        let total = started.elapsed().as_secs_f64();
        if !self.args.quiet || self.args.json {
            table.row(run, &result, total, &dir);
        }
        if !result.complete && self.root {
            eprintln!(
                "run {:?} interrupted at step {} of {}: results written to {} with \"complete\": false",
                run.name,
                result.steps,
                result.requested_steps,
                dir.display()
            );
        }
        Ok(())
    }
}

impl Job<'_> {
    /// Writes a run's results (rank 0 of a sharded job, from the parts every other rank
    /// sends it in turn; the other ranks send theirs and write nothing).
    fn write(
        &self,
        dir: &Path,
        run: &NamedRun,
        r: &RunResult,
        layout: Option<&cluster::ShardLayout>,
    ) -> std::io::Result<()> {
        let (scenario, format) = (&self.args.scenario, self.args.format);
        match (self.cluster, layout) {
            (Some(c), Some(layout)) if c.is_root() => {
                let (mut traces, mut agents) = (c.trace_parts(r, layout), c.agent_parts(r, layout));
                let tables = Tables {
                    traces: (&mut traces, layout.traced.len()),
                    agents: &mut agents,
                    caveats: layout.caveats.as_deref(),
                };
                let written = write_run(dir, scenario, self.file, run, r, format, tables);
                // Every trace and part not written (after a failure) is still taken, in
                // order: its rank waits for it.
                traces.for_each(drop);
                agents.for_each(drop);
                written
            }
            (Some(c), Some(layout)) => {
                c.send_parts(r, layout);
                Ok(())
            }
            _ => {
                let tables = Tables {
                    traces: (&mut r.traces.iter().map(Cow::Borrowed), r.traces.len()),
                    agents: &mut std::iter::once(AgentPart::whole(r)),
                    caveats: None,
                };
                write_run(dir, scenario, self.file, run, r, format, tables)
            }
        }
    }
}
