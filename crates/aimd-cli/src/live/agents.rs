//! `aimd-cli agents`: a scenario's agents (all, or a range) in this process, each with its
//! own UDP socket and report key, moving in one engine that takes its bits from the control
//! unit (docs/live.md). A host of every agent writes the run's results as `aimd-cli run`
//! does: in lockstep, the same files byte for byte (wall times aside).

use super::{Common, net::Net, parse_addr, parse_duration, parse_range, selected};
use crate::output::AgentPart;
use crate::{Failure, Format, Tables, signals};
use aimd_core::{ChangeKind, PopulationChange, PopulationSchedule, RunConfig, RunResult, ScenarioFile, Simulation};
use aimd_live::frame::Mode;
use aimd_live::host::{FleetSource, Timing};
use aimd_live::keyfiles::AgentKeys;
use aimd_live::{Fleet, Joined, differences, run_params};
use clap::Args;
use std::borrow::Cow;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Duration;

#[derive(Args, Debug)]
pub(crate) struct AgentsArgs {
    /// The scenario file (TOML), with the agents' costs.
    scenario: PathBuf,
    /// The control unit's address (`aimd-cli serve --listen`); with --transport mqtt the
    /// agents reach it through the broker instead.
    #[arg(long, value_parser = parse_addr)]
    connect: Option<SocketAddr>,
    /// The key directory of these agents (`aimd-cli keygen --agents`): control.pub and
    /// agents.keys; a directory with the control unit's secrets is refused.
    #[arg(long)]
    keys: PathBuf,
    /// The agents to run, A..B [default: every agent of the scenario].
    #[arg(long, value_parser = parse_range)]
    agents: Option<std::ops::Range<usize>>,
    /// The local address of the agents' sockets (port 0 each).
    #[arg(long, default_value = "0.0.0.0", value_parser = |s: &str| s.parse::<std::net::IpAddr>().map_err(|e| e.to_string()))]
    bind: std::net::IpAddr,
    /// Nothing valid from the control unit for this long: the agents say hello again.
    #[arg(long, default_value = "2s", value_parser = parse_duration)]
    rejoin_after: Duration,
    /// Joining fails after this long without a welcome.
    #[arg(long, default_value = "30s", value_parser = parse_duration)]
    join_timeout: Duration,
    #[command(flatten)]
    net: Net,
    #[command(flatten)]
    common: Common,
}

pub(crate) fn run(a: &AgentsArgs) -> Result<(), Failure> {
    signals::install_signal_handler();
    let keys = AgentKeys::read(&a.keys).map_err(|e| Failure::Input(e.to_string()))?;
    let file = crate::load(&a.scenario)?;
    let n = file.scenario.n_agents();
    let range = a.agents.clone().unwrap_or(0..n);
    if range.end > n {
        return Err(Failure::Input(format!(
            "--agents {}..{}: the scenario has {n} agents",
            range.start, range.end
        )));
    }
    let mut secrets = Vec::with_capacity(range.len());
    for i in range.clone() {
        secrets.push(keys.key(&a.keys, i as u32).map_err(|e| Failure::Input(e.to_string()))?);
    }
    let runs = selected(&file, a.common.run.as_deref())?;
    let (transport, control) = a.net.agents(a.connect, a.bind, range.clone())?;
    let timing = Timing {
        resend_after: a.common.resend_after,
        rejoin_after: a.rejoin_after,
        join_timeout: a.join_timeout,
    };
    let stop: Arc<dyn Fn() -> bool + Send + Sync> = Arc::new(signals::interrupted);
    let fleet = Fleet::new(
        transport,
        control,
        range.start as u32,
        &secrets,
        keys.public,
        timing,
        stop,
    );
    let fleet = Arc::new(Mutex::new(fleet));
    let out = super::out_dir(&a.common, &a.scenario, "agents");
    for (index, run) in runs {
        let dir = out.join(&run.name);
        let host = Host {
            a,
            file: &file,
            fleet: &fleet,
            range: range.clone(),
        };
        host.carry_out(index, run, &dir)?;
    }
    Ok(())
}

/// What one host of agents needs for each run.
struct Host<'a> {
    a: &'a AgentsArgs,
    file: &'a ScenarioFile,
    fleet: &'a Arc<Mutex<Fleet>>,
    range: std::ops::Range<usize>,
}

fn lock(f: &Arc<Mutex<Fleet>>) -> std::sync::MutexGuard<'_, Fleet> {
    f.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

impl Host<'_> {
    /// Joins the control unit's session of this run and runs it (again from the start in a
    /// new session when the control unit restarts), then writes the results.
    fn carry_out(&self, index: usize, run: &aimd_core::NamedRun, dir: &std::path::Path) -> Result<(), Failure> {
        let mut next: Option<Joined> = None;
        loop {
            let joined = match next.take() {
                Some(j) => lock(self.fleet).adopt(j),
                None => lock(self.fleet).join().map_err(|e| Failure::Run(e.to_string()))?,
            };
            self.check(index, run, &joined)?;
            if !self.a.common.quiet {
                crate::error_line(&format!(
                    "aimd-cli agents: run {:?}: agents {}..{} joined session {:016x} at step {}",
                    run.name, self.range.start, self.range.end, joined.session, joined.step
                ));
            }
            let config = self.config(&run.config, joined.step)?;
            let sim = Simulation::new(self.file.scenario.clone(), config).map_err(Failure::from_core)?;
            let source = Box::new(FleetSource(self.fleet.clone()));
            let result = sim
                .run_remote(&mut (), self.range.clone(), source)
                .map_err(|e| Failure::Run(format!("run {:?} failed: {e}", run.name)))?;
            let mut fleet = lock(self.fleet);
            if let Some(e) = fleet.error.take() {
                return Err(Failure::Run(format!("run {:?}: {e}", run.name)));
            }
            if let Some(j) = fleet.restarted.take() {
                crate::error_line(&format!(
                    "aimd-cli agents: the control unit restarted (new session {:016x}): run {:?} starts over",
                    j.session, run.name
                ));
                next = Some(j);
                continue;
            }
            let interrupted = fleet.interrupted;
            let _ = fleet.say_goodbye(); // an end came early: the control unit stops answering
            let mut result = result;
            if interrupted {
                let _ = fleet.goodbye(result.steps);
            } else if result.complete {
                let now = aimd_core::Exchange {
                    step: result.steps,
                    agents: self.range.clone(),
                    demand: &result.demand,
                    active: None,
                };
                result.complete = fleet.finish(&now).map_err(|e| Failure::Run(e.to_string()))?;
            }
            drop(fleet);
            self.write(dir, run, &result)?;
            return if interrupted || !result.complete {
                Err(Failure::Interrupted)
            } else {
                Ok(())
            };
        }
    }

    /// The control unit must run what this scenario says, else nothing is comparable.
    fn check(&self, index: usize, run: &aimd_core::NamedRun, j: &Joined) -> Result<(), Failure> {
        if matches!(j.params.mode, Mode::Periodic { .. }) && self.range.len() > 1 {
            return Err(Failure::Input(
                "a periodic run's agents each act on the bits their own socket received: host one agent per \
                 process (--agents I..I+1) or use the Agent library"
                    .into(),
            ));
        }
        let want = run_params(&self.file.scenario, &run.config, index, j.params.mode).map_err(Failure::Input)?;
        if j.params.run_index as usize != index {
            return Err(Failure::Input(format!(
                "the control unit runs run {} of its scenario, this host run {index} ({:?}): pass the same --run",
                j.params.run_index, run.name
            )));
        }
        match differences(&j.params, &want) {
            None => Ok(()),
            Some(d) => Err(Failure::Input(format!(
                "the control unit runs another scenario than {}: {d}",
                self.a.scenario.display()
            ))),
        }
    }

    /// The run's configuration; joined at `k0 > 0` (a run in progress), this host's agents
    /// are absent until then and join from zero at `k0` (the engine's churn semantics).
    fn config(&self, c: &RunConfig, k0: u64) -> Result<RunConfig, Failure> {
        let mut c = c.clone();
        if k0 == 0 {
            return Ok(c);
        }
        let n = self.file.scenario.n_agents();
        let p = c.population.drawn(n, c.steps).map_err(Failure::from_core)?.into_owned();
        let mut active = vec![true; n];
        for &i in &p.absent_at_start {
            active[i] = false;
        }
        let mut later = Vec::new();
        for ch in p.changes.iter().copied() {
            if ch.step <= k0 {
                active[ch.agent] = ch.kind == ChangeKind::Join;
            } else {
                later.push(ch);
            }
        }
        let hosted = |i: usize| self.range.contains(&i);
        let absent_at_start: Vec<usize> = (0..n).filter(|&i| !active[i] || hosted(i)).collect();
        let mut changes: Vec<PopulationChange> = (0..n)
            .filter(|&i| active[i] && hosted(i))
            .map(|agent| PopulationChange {
                step: k0,
                agent,
                kind: ChangeKind::Join,
            })
            .collect();
        changes.extend(later);
        c.population = PopulationSchedule {
            absent_at_start,
            changes,
            random: None,
        };
        Ok(c)
    }

    /// A host of every agent writes the run's results as `aimd-cli run` does.
    fn write(&self, dir: &std::path::Path, run: &aimd_core::NamedRun, r: &RunResult) -> Result<(), Failure> {
        let counters = lock(self.fleet).counters.clone();
        if self.range != (0..self.file.scenario.n_agents()) {
            if !self.a.common.quiet {
                crate::error_line(&format!(
                    "aimd-cli agents: run {:?} done at step {} (a host of some agents writes no results){}",
                    run.name,
                    r.steps,
                    super::rejected_line(&counters)
                ));
            }
            return Ok(());
        }
        crate::create_out_dir(dir)?;
        crate::staged::remove_stale_temporaries(dir);
        let tables = Tables {
            traces: (&mut r.traces.iter().map(Cow::Borrowed), r.traces.len()),
            agents: &mut std::iter::once(AgentPart::whole(r)),
            caveats: None,
        };
        crate::write_run(dir, &self.a.scenario, self.file, run, r, Format::Csv, tables).map_err(|e| {
            Failure::Run(format!(
                "cannot write the results of run {:?} to {}: {e}",
                run.name,
                dir.display()
            ))
        })?;
        // What this host counted, beside the run's results (which are those of `run`).
        crate::staged::write_atomic(&dir.join("live.json"), |w| {
            serde_json::to_writer_pretty(&mut *w, &super::counters_json(&counters))?;
            w.write_all(b"\n")
        })
        .map_err(|e| Failure::Run(format!("cannot write {}: {e}", dir.join("live.json").display())))?;
        if !self.a.common.quiet {
            crate::error_line(&format!(
                "aimd-cli agents: run {:?}: {} steps, complete {}, results in {}{}",
                run.name,
                r.steps,
                r.complete,
                dir.display(),
                super::rejected_line(&counters)
            ));
        }
        Ok(())
    }
}
