//! `aimd-cli serve`: the control unit of a scenario's runs, live (docs/live.md).
//!
//! It reads the resources' public parameters and the runs' settings (their capacity
//! schedules too) from the scenario, never an agent's cost (the scenario is loaded holding
//! no agent's costs), and writes per run `summary.json` and `timeseries.csv` of what it
//! observed and sent.

use super::{Common, net::Net, parse_addr, parse_duration, selected};
use crate::output::num;
use crate::staged;
use crate::{Failure, signals};
use aimd_core::{NamedRun, ScenarioFile};
use aimd_live::frame::Mode;
use aimd_live::keyfiles::ControlKeys;
use aimd_live::meter::{self, CapacityMeter, Meter};
use aimd_live::transport::Transport;
use aimd_live::{ControlService, Counters, Outcome, ServiceConfig, run_params};
use clap::Args;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

#[derive(Args, Debug)]
pub(crate) struct ServeArgs {
    /// The scenario file (TOML): its resources and runs; no agent's cost is read.
    scenario: PathBuf,
    /// The UDP address to listen on (port 0: a free one, printed at start); with
    /// --transport mqtt the control unit listens on its topics instead.
    #[arg(long, value_parser = parse_addr)]
    listen: Option<SocketAddr>,
    /// The control unit's key directory (`aimd-cli keygen --out DIR`).
    #[arg(long)]
    keys: PathBuf,
    /// Step on a clock of this period (e.g. 10ms) instead of in lockstep.
    #[arg(long, value_parser = parse_duration)]
    period: Option<Duration>,
    /// Serve the counters as Prometheus text at http://ADDR/metrics.
    #[arg(long, value_parser = parse_addr)]
    metrics: Option<SocketAddr>,
    /// Agents that must join before step 0 [default: every agent of the scenario].
    #[arg(long)]
    expect: Option<usize>,
    /// How long to wait for them.
    #[arg(long, default_value = "60s", value_parser = parse_duration)]
    start_timeout: Duration,
    /// An agent not heard from for this long counts as leaving (it can rejoin).
    #[arg(long, default_value = "5s", value_parser = parse_duration)]
    agent_timeout: Duration,
    /// Sense the totals with this command (run by `sh -c`) instead of the agents' reports:
    /// for each step it reads the step number on stdin and prints one line of the
    /// resources' totals (docs/live.md, "A real meter").
    #[arg(long, value_name = "COMMAND")]
    meter: Option<String>,
    /// How long the meter may take to answer.
    #[arg(long, default_value = "5s", value_parser = parse_duration)]
    meter_timeout: Duration,
    /// Sense the capacities with this command (run by `sh -c`): for each step it reads the
    /// step number on stdin and prints one line of the resources' capacities, each finite
    /// and > 0, which that step's totals are compared with. It takes precedence over the
    /// scenario's capacity schedule; it can be combined with --meter (one senses the use,
    /// the other the headroom) (docs/live.md, "A moving capacity").
    #[arg(long, value_name = "COMMAND")]
    capacity_meter: Option<String>,
    /// How long the capacity meter may take to answer.
    #[arg(long, default_value = "5s", value_parser = parse_duration)]
    capacity_meter_timeout: Duration,
    #[command(flatten)]
    net: Net,
    #[command(flatten)]
    common: Common,
}

pub(crate) fn run(a: &ServeArgs) -> Result<(), Failure> {
    signals::install_signal_handler();
    ControlKeys::read(&a.keys).map_err(|e| Failure::Input(e.to_string()))?;
    // The scenario holding no agent's costs: only the count of agents is read.
    let none = |_: usize| 0..0;
    let file = ScenarioFile::from_path_span(&a.scenario, Some(&none))
        .map_err(|e| Failure::Input(format!("{}: {e}", a.scenario.display())))?;
    let runs = selected(&file, a.common.run.as_deref())?;
    let mode = match a.period {
        None => Mode::Lockstep,
        Some(p) => Mode::Periodic {
            period_us: (p.as_micros() as u64).max(1),
        },
    };
    let mut transport: Box<dyn Transport> = a.net.control(a.listen)?;
    let counters = Arc::new(Counters::default());
    if let Some(m) = a.metrics {
        let at = aimd_live::metrics::serve(m, counters.clone())
            .map_err(|e| Failure::Input(format!("--metrics {m}: {e}")))?;
        crate::error_line(&format!("aimd-cli serve: metrics on http://{at}/metrics"));
    }
    let out = super::out_dir(&a.common, &a.scenario, "control");
    for (index, run) in runs {
        let (mut svc, sensed_by, capacity_from) = service(a, &file, (index, run), mode, transport, &counters)?;
        // The readiness line tests and scripts wait for (the port when --listen had 0).
        crate::error_line(&format!(
            "aimd-cli serve: run {:?} listening on {} (session {:016x}), waiting for {} agents",
            run.name,
            svc.local_addr(),
            svc.session(),
            a.expect.unwrap_or(file.scenario.n_agents())
        ));
        let outcome = svc
            .run(&signals::interrupted)
            .map_err(|e| Failure::Run(format!("run {:?}: {e}", run.name)))?;
        let dir = out.join(&run.name);
        crate::create_out_dir(&dir)?;
        let about = About {
            name: &run.name,
            transport: svc.local_addr(),
            meter: sensed_by,
            capacity: capacity_from,
        };
        write(&dir, &file, &about, &outcome, &counters).map_err(|e| {
            Failure::Run(format!(
                "cannot write the results of run {:?} to {}: {e}",
                run.name,
                dir.display()
            ))
        })?;
        if !a.common.quiet {
            crate::error_line(&format!(
                "aimd-cli serve: run {:?}: {} steps, complete {}, results in {}",
                run.name,
                outcome.steps,
                outcome.complete,
                dir.display()
            ));
        }
        if !outcome.complete {
            return Err(Failure::Interrupted);
        }
        transport = svc.into_transport();
    }
    Ok(())
}

/// The control unit of run `index` over `transport`, with its meters; and where its totals
/// and (when they may move) its capacities come from, for the summary.
fn service(
    a: &ServeArgs,
    file: &ScenarioFile,
    (index, run): (usize, &NamedRun),
    mode: Mode,
    transport: Box<dyn Transport>,
    counters: &Arc<Counters>,
) -> Result<(ControlService, String, Option<String>), Failure> {
    let params = run_params(&file.scenario, &run.config, index, mode).map_err(Failure::Input)?;
    let cfg = ServiceConfig {
        params,
        resources: file.scenario.resources().to_vec(),
        policy: run.config.control.clone(),
        capacity: run.config.capacity.clone(),
        record_every: run.config.record_every,
        expect: a.expect.unwrap_or(file.scenario.n_agents()),
        start_timeout: a.start_timeout,
        agent_timeout: a.agent_timeout,
        resend_after: a.common.resend_after,
    };
    let keys = ControlKeys::read(&a.keys).map_err(|e| Failure::Input(e.to_string()))?;
    let meter = meter_of(a, file)?;
    let sensed_by = meter.describe();
    let capacity_meter = capacity_meter_of(a, file)?;
    // The capacity meter takes precedence over the schedule.
    let capacity_from = match &capacity_meter {
        Some(m) => Some(m.describe()),
        None => (!run.config.capacity.is_constant()).then(|| "schedule".to_string()),
    };
    let mut svc = ControlService::new(cfg, keys, transport, counters.clone())
        .map_err(|e| Failure::Run(e.to_string()))?
        .with_meter(meter);
    if let Some(m) = capacity_meter {
        svc = svc.with_capacity_meter(m);
    }
    Ok((svc, sensed_by, capacity_from))
}

/// The run's meter: the agents' reports, or `--meter`'s command.
fn meter_of(a: &ServeArgs, file: &ScenarioFile) -> Result<Box<dyn Meter>, Failure> {
    match &a.meter {
        None => Ok(Box::new(meter::Reports)),
        Some(command) => {
            let names = file.scenario.resources().iter().map(|r| r.name.clone()).collect();
            let m = meter::Command::spawn(command, names, a.meter_timeout)
                .map_err(|e| Failure::Input(format!("--meter: {e}")))?;
            Ok(Box::new(m))
        }
    }
}

/// `--capacity-meter`'s command, started for one run.
fn capacity_meter_of(a: &ServeArgs, file: &ScenarioFile) -> Result<Option<Box<dyn CapacityMeter>>, Failure> {
    let Some(command) = &a.capacity_meter else {
        return Ok(None);
    };
    let names = file.scenario.resources().iter().map(|r| r.name.clone()).collect();
    let m = meter::CapacityCommand::spawn(command, names, a.capacity_meter_timeout)
        .map_err(|e| Failure::Input(format!("--capacity-meter: {e}")))?;
    Ok(Some(Box::new(m)))
}

/// What the summary says of a run besides its outcome.
struct About<'a> {
    name: &'a str,
    transport: String,
    meter: String,
    /// Where the capacities came from (`schedule`, `command "..."`), when they may move.
    capacity: Option<String>,
}

/// Columns of the control unit's `timeseries.csv`: the first five are those of
/// `aimd-cli run`'s, with the same values in a lockstep run. When the capacities move (a
/// schedule or `--capacity-meter`) a last column `capacity` holds `C_j(k)`, the capacity
/// that step's totals were compared with (those of `aimd-cli run`'s `capacity` column, for
/// a schedule).
pub(crate) const CONTROL_COLUMNS: [&str; 9] = [
    "step",
    "resource",
    "total_demand",
    "events",
    "threshold",
    "agents_alive",
    "reports_late",
    "reports_missing",
    "frames_rejected",
];

fn write(dir: &Path, file: &ScenarioFile, about: &About<'_>, o: &Outcome, c: &Counters) -> std::io::Result<()> {
    let names: Vec<&str> = file.scenario.resources().iter().map(|r| r.name.as_str()).collect();
    let moving = about.capacity.is_some();
    let table = staged::stage(&dir.join("timeseries.csv"), |w| {
        let more = if moving { ",capacity" } else { "" };
        writeln!(w, "{}{more}", CONTROL_COLUMNS.join(","))?;
        for r in &o.records {
            for (j, res) in names.iter().enumerate() {
                let (mut total, mut gamma, mut cap) = (String::new(), String::new(), String::new());
                num(&mut total, r.total_demand[j]);
                num(&mut gamma, r.threshold[j]);
                if let Some(&c) = r.capacity.get(j) {
                    cap.push(',');
                    num(&mut cap, c);
                }
                writeln!(
                    w,
                    "{},{res},{total},{},{gamma},{},{},{},{}{cap}",
                    r.step, r.events[j], r.agents_alive, r.reports_late, r.reports_missing, r.frames_rejected
                )?;
            }
        }
        Ok(())
    })?;
    let mut summary = serde_json::json!({
        "run": about.name,
        "side": "control",
        "transport": about.transport,
        "meter": about.meter,
        "session": format!("{:016x}", o.session),
        "steps": o.steps,
        "complete": o.complete,
        "agents": file.scenario.n_agents(),
        "resources": names,
        "events": o.events,
        "thresholds": o.thresholds,
        "wall_seconds": o.wall_seconds,
        "live": super::counters_json(c),
    });
    if let Some(from) = &about.capacity {
        // C_j(K): the capacities in force at the last step recorded.
        let last = o.records.last().map_or(&[][..], |r| &r.capacity);
        summary["capacity"] = serde_json::json!({ "from": from, "last": last });
    }
    let summary = staged::stage(&dir.join("summary.json"), |w| {
        serde_json::to_writer_pretty(&mut *w, &summary)?;
        w.write_all(b"\n")
    })?;
    // Both files complete before the earlier results are touched, the summary last.
    staged::replace_results(dir, "summary.json", &[], vec![table], summary)
}
