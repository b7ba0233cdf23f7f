//! `aimd-cli keygen / serve / agents`: the protocol live over UDP, or over MQTT through a
//! broker (docs/live.md), built with the `live` feature (MQTT: the `mqtt` feature).

mod agents;
mod keygen;
mod net;
mod serve;

use crate::Failure;
use clap::{Args, Subcommand};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

/// The live commands, flattened into `aimd-cli`'s own.
#[derive(Subcommand, Debug)]
pub(crate) enum LiveCommand {
    /// Write the keys of a live run: the control unit's (`--out DIR`) and, with `--agents`,
    /// a directory for a host of those agents (DIR/agents: control.pub and agents.keys).
    Keygen(keygen::KeygenArgs),
    /// The control unit as a service: runs a scenario's runs live (UDP, or MQTT), writing
    /// summary.json and timeseries.csv of what it observed and sent (docs/live.md).
    Serve(Box<serve::ServeArgs>),
    /// Run a scenario's agents (all by default) in this process against a control unit,
    /// each with its own socket and key; writes the run's results like `aimd-cli run`.
    Agents(Box<agents::AgentsArgs>),
}

/// Options both sides share.
#[derive(Args, Debug, Clone)]
pub(crate) struct Common {
    /// Only this run of the scenario file [default: every run, in order].
    #[arg(long)]
    run: Option<String>,
    /// Output directory [default: out/live/<scenario file stem>/<side>].
    #[arg(long, short)]
    out: Option<PathBuf>,
    /// Lockstep: a report (or the bits) not in after this long is asked for again.
    #[arg(long, default_value = "200ms", value_parser = parse_duration)]
    resend_after: Duration,
    /// No progress lines.
    #[arg(long, short)]
    quiet: bool,
}

/// Parses `10ms`, `2s`, `1.5s`, `500us`, `1m`.
pub(crate) fn parse_duration(s: &str) -> Result<Duration, String> {
    let s = s.trim();
    let split = s.find(|c: char| c.is_ascii_alphabetic()).unwrap_or(s.len());
    let (num, unit) = s.split_at(split);
    let v: f64 = num
        .parse()
        .map_err(|_| format!("{s:?} is not a duration: expected a number and a unit, e.g. 10ms, 2s"))?;
    let scale = match unit {
        "us" => 1e-6,
        "ms" => 1e-3,
        "s" | "" => 1.0,
        "m" => 60.0,
        _ => return Err(format!("{s:?}: unknown unit {unit:?} (us, ms, s, m)")),
    };
    let secs = v * scale;
    if !(secs.is_finite() && secs > 0.0 && secs <= 86_400.0) {
        return Err(format!("{s:?} is out of range: expected a duration in (0, 1 day]"));
    }
    Ok(Duration::from_secs_f64(secs))
}

/// Parses `A..B` (agents A to B-1) or `A` (one agent).
pub(crate) fn parse_range(s: &str) -> Result<std::ops::Range<usize>, String> {
    let bad = || format!("{s:?} is not a range of agents: expected A..B (A < B) or A");
    match s.split_once("..") {
        Some((a, b)) => {
            let (a, b): (usize, usize) = (
                a.trim().parse().map_err(|_| bad())?,
                b.trim().parse().map_err(|_| bad())?,
            );
            if a < b { Ok(a..b) } else { Err(bad()) }
        }
        None => {
            let a: usize = s.trim().parse().map_err(|_| bad())?;
            Ok(a..a + 1)
        }
    }
}

pub(crate) fn parse_addr(s: &str) -> Result<SocketAddr, String> {
    use std::net::ToSocketAddrs;
    s.to_socket_addrs()
        .map_err(|e| format!("{s:?} is not an address HOST:PORT: {e}"))?
        .next()
        .ok_or_else(|| format!("{s:?} resolves to no address"))
}

/// Carries out a live command.
pub(crate) fn execute(c: LiveCommand) -> Result<(), Failure> {
    match c {
        LiveCommand::Keygen(a) => keygen::run(&a),
        LiveCommand::Serve(a) => serve::run(&a),
        LiveCommand::Agents(a) => agents::run(&a),
    }
}

/// The runs of the file a live command carries out (`--run`, or all), with their index.
pub(crate) fn selected<'f>(
    file: &'f aimd_core::ScenarioFile,
    only: Option<&str>,
) -> Result<Vec<(usize, &'f aimd_core::NamedRun)>, Failure> {
    if file.sweep.is_some() {
        return Err(Failure::Input("a live run carries out [[runs]], not a [sweep]".into()));
    }
    let runs: Vec<_> = file
        .runs
        .iter()
        .enumerate()
        .filter(|(_, r)| only.is_none_or(|o| o == r.name))
        .collect();
    if runs.is_empty() {
        let names: Vec<&str> = file.runs.iter().map(|r| r.name.as_str()).collect();
        return Err(Failure::Input(format!(
            "--run {:?}: no such run in the file (its runs: {})",
            only.unwrap_or_default(),
            names.join(", ")
        )));
    }
    Ok(runs)
}

/// The output directory of one side: `--out`, or out/live/<stem>/<side>.
pub(crate) fn out_dir(common: &Common, scenario: &std::path::Path, side: &str) -> PathBuf {
    common.out.clone().unwrap_or_else(|| {
        let stem = scenario.file_stem().map_or("scenario".into(), |s| s.to_string_lossy());
        PathBuf::from("out").join("live").join(stem.as_ref()).join(side)
    })
}

/// What a side counted (frames rejected by reason, traffic, joins and leaves, late and
/// missing reports, bits resent or missed), for its summary.
pub(crate) fn counters_json(c: &aimd_live::Counters) -> serde_json::Value {
    use aimd_live::Counters;
    let rejected: serde_json::Map<String, serde_json::Value> = c
        .rejections()
        .into_iter()
        .map(|(k, v)| (k.to_string(), v.into()))
        .collect();
    let get = |v: &std::sync::atomic::AtomicU64| Counters::get(v);
    serde_json::json!({
        "frames_rejected": rejected,
        "frames_received": get(&c.frames_in),
        "frames_sent": get(&c.frames_out),
        "bytes_received": get(&c.bytes_in),
        "bytes_sent": get(&c.bytes_out),
        "joins": get(&c.joins),
        "leaves": get(&c.leaves),
        "timeouts": get(&c.timeouts),
        "reports_late": get(&c.reports_late),
        "reports_missing": get(&c.reports_missing),
        "bits_resent": get(&c.resends),
        "bits_missed": get(&c.bits_missed),
    })
}

/// `, frames rejected: bad_auth 3, replay 1` when some were (else nothing).
pub(crate) fn rejected_line(c: &aimd_live::Counters) -> String {
    let some: Vec<String> = c
        .rejections()
        .into_iter()
        .filter(|(_, n)| *n > 0)
        .map(|(k, n)| format!("{k} {n}"))
        .collect();
    if some.is_empty() {
        String::new()
    } else {
        format!(", frames rejected: {}", some.join(", "))
    }
}
