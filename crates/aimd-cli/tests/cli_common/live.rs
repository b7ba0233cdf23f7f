//! Helpers of the live end-to-end tests: processes reaped at the end, `serve` started and
//! awaited by its readiness lines, the metrics endpoint read.

use super::bin;
use std::io::{BufRead, BufReader, Read, Write};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Children killed when the test ends, passing or not.
pub struct Reaper(pub Vec<Child>);

impl Drop for Reaper {
    fn drop(&mut self) {
        for c in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Runs the binary, which must succeed.
pub fn run_ok(args: &[&str]) {
    let out = Command::new(bin()).args(args).output().unwrap();
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// A started `serve`: the child, what it listens on (`udp ADDR` or `mqtt ...`), the metrics
/// address when `--metrics` was given, and its stderr lines so far (later ones are read on a
/// thread and kept in `rest`).
pub struct Served {
    pub child: Child,
    pub listening: String,
    pub metrics: Option<String>,
    pub rest: std::sync::Arc<std::sync::Mutex<Vec<String>>>,
}

/// Starts `serve` and waits for its readiness line.
pub fn serve(args: &[&str]) -> Served {
    let mut child = Command::new(bin())
        .arg("serve")
        .args(args)
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stderr.take().unwrap()).lines();
    let (mut listening, mut metrics) = (None, None);
    let mut seen = Vec::new();
    while listening.is_none() {
        let line = lines
            .next()
            .unwrap_or_else(|| panic!("serve ended before it said it listens: {seen:?}"))
            .unwrap();
        if let Some(rest) = line.split("metrics on http://").nth(1) {
            metrics = Some(rest.trim_end_matches("/metrics").to_string());
        }
        if let Some(rest) = line.split("listening on ").nth(1) {
            listening = Some(rest.split(" (session").next().unwrap().to_string());
        }
        seen.push(line);
    }
    let rest = std::sync::Arc::new(std::sync::Mutex::new(seen));
    let keep = rest.clone();
    // Keep reading its stderr so that it never blocks on a full pipe.
    std::thread::spawn(move || {
        for l in lines.map_while(Result::ok) {
            keep.lock().unwrap().push(l);
        }
    });
    Served {
        child,
        listening: listening.unwrap(),
        metrics,
        rest,
    }
}

/// One value of a control unit's metrics (`None`: not serving).
pub fn metric(addr: &str, name: &str) -> Option<u64> {
    let mut s = std::net::TcpStream::connect(addr).ok()?;
    s.write_all(b"GET /metrics HTTP/1.1\r\nHost: x\r\n\r\n").ok()?;
    let mut text = String::new();
    s.read_to_string(&mut text).ok()?;
    text.lines()
        .find_map(|l| l.strip_prefix(name).and_then(|v| v.strip_prefix(' ')))
        .and_then(|v| v.trim().parse().ok())
}

/// Waits until `cond` holds, failing after two minutes.
pub fn until(what: &str, cond: impl FnMut() -> bool) {
    until_within(what, Duration::from_secs(120), cond);
}

/// Waits until `cond` holds, failing after `limit`.
pub fn until_within(what: &str, limit: Duration, mut cond: impl FnMut() -> bool) {
    let start = Instant::now();
    while !cond() {
        assert!(start.elapsed() < limit, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The UDP address a started `serve` listens on.
pub fn udp(served: &Served) -> String {
    let addr = served.listening.strip_prefix("udp ").expect("serve listens on UDP");
    addr.split_whitespace().next().unwrap().to_string()
}

/// A file's text.
pub fn read(p: &std::path::Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// A JSON file.
pub fn json(p: &std::path::Path) -> serde_json::Value {
    serde_json::from_str(&read(p)).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// summary.json without the wall times (of the run and of the optimum's solve).
pub fn summary(p: &std::path::Path) -> serde_json::Value {
    let mut v = json(p);
    v.as_object_mut().unwrap().remove("wall_seconds");
    if let Some(o) = v.get_mut("optimum").and_then(|o| o.as_object_mut()) {
        o.remove("seconds");
    }
    v
}

/// The columns `cols` of a CSV's rows (by header name), each row's cells joined by commas.
pub fn columns(text: &str, cols: &[&str]) -> Vec<String> {
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let at: Vec<usize> = cols
        .iter()
        .map(|c| {
            header
                .iter()
                .position(|h| h == c)
                .unwrap_or_else(|| panic!("no column {c} in {header:?}"))
        })
        .collect();
    lines
        .map(|l| {
            let cells: Vec<&str> = l.split(',').collect();
            at.iter().map(|&i| cells[i]).collect::<Vec<_>>().join(",")
        })
        .collect()
}

/// The live run's files in `got` are those of `aimd-cli run` in `want`, for each run.
pub fn same_files(want: &std::path::Path, got: &std::path::Path, runs: &[&str]) {
    for run in runs {
        for file in ["agents.csv", "timeseries.csv", "traces.csv"] {
            if file == "traces.csv" && !want.join(run).join(file).exists() {
                continue;
            }
            let (a, b) = (read(&want.join(run).join(file)), read(&got.join(run).join(file)));
            assert!(a == b, "{run}/{file}: the live run's file differs from aimd-cli run's");
        }
        assert_eq!(
            summary(&got.join(run).join("summary.json")),
            summary(&want.join(run).join("summary.json")),
            "{run}/summary.json"
        );
    }
}

/// The paper's three resources (RAM, CPU, disk: its alpha, beta and Gamma) with capacities
/// `caps`, and `count` tourist agents of draw `seed`: the scenario every live test starts
/// from, its runs appended.
pub fn paper_head(caps: [f64; 3], count: usize, seed: u64) -> String {
    let params = [("RAM", 0.025, 0.7), ("CPU", 0.02, 0.85), ("disk", 0.0225, 0.75)];
    let mut text = String::new();
    for ((name, alpha, beta), c) in params.into_iter().zip(caps) {
        text.push_str(&format!(
            "[[resources]]\nname = \"{name}\"\ncapacity = {c:?}\nalpha = {alpha:?}\nbeta = {beta:?}\n\
             gamma_norm = 0.011111111111111112\n\n"
        ));
    }
    text.push_str(&format!("[agents]\ntourist = {{ count = {count}, seed = {seed} }}\n"));
    text
}

/// Every agent of `scenario` (`aimd-cli agents`, keys in `keys`, results in `out`) against
/// the control unit at `addr`, to the end; then the control unit, the first child of
/// `reaper`, to its end. Both must succeed.
pub fn agents_to_the_end(
    scenario: &str,
    addr: &str,
    keys: &std::path::Path,
    out: &std::path::Path,
    reaper: &mut Reaper,
) {
    let host = Command::new(bin())
        .args(["agents", scenario, "--connect", addr, "--keys", keys.to_str().unwrap()])
        .args(["--out", out.to_str().unwrap(), "--quiet", "--bind", "127.0.0.1"])
        .stdout(Stdio::null())
        .output()
        .unwrap();
    assert!(
        host.status.success(),
        "agents: {}",
        String::from_utf8_lossy(&host.stderr)
    );
    let status = reaper.0[0].wait().unwrap();
    assert!(status.success(), "serve exited with {status}");
}

/// The columns `cols` of the control unit's `timeseries.csv` at `cu` are those of `aimd-cli
/// run`'s at `sim`, row for row.
pub fn same_columns(sim: &std::path::Path, cu: &std::path::Path, cols: &[&str], run: &str) {
    let (sim, cu) = (read(sim), read(cu));
    assert_eq!(
        columns(&cu, cols),
        columns(&sim, cols),
        "{run}: the control unit's columns"
    );
}
