//! `aimd-cli serve / agents --transport mqtt` through a real Mosquitto broker, which each test
//! starts on a free loopback port with a generated configuration and stops at its end
//! (`aimd_live::mosquitto`; `scripts/mqtt-deps.sh` installs the broker):
//!
//! - the lockstep run through the broker writes the files of `aimd-cli run` byte for byte,
//!   for D-AIMD, S-AIMD and classic AIMD with delay and churn;
//! - the broker restarted mid-run, down for longer than `--agent-timeout`: the clients
//!   reconnect, no agent is taken for gone, and the files are still those of `aimd-cli run`;
//!   a broker gone for good stops both sides with an error naming it, writing no results;
//! - another client of the broker forges an agent's reports and the control unit's bits:
//!   every forgery is rejected and counted, and the run is unchanged;
//! - TLS and a password are passed through to a broker that requires them; a wrong password,
//!   an unknown certificate authority and a password file others can read are clear errors.

use aimd_live::auth::{Secret, Signing};
use aimd_live::frame::{Frame, Kind, Writer};
use aimd_live::mosquitto::Mosquitto;
use aimd_live::transport::mqtt::{Broker, Mqtt, Role};
use aimd_live::transport::{Batch, Peer, Transport};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

mod cli_common;
use cli_common::bin;
use cli_common::live::{Reaper, json, metric, paper_head, read, run_ok, same_files, serve, until};

/// The scenario of these tests: scenario runs over the paper's resources.
fn scenario_text() -> String {
    format!("{}{}", paper_head([32.0, 20.0, 25.0], 30, 1), SCENARIO_RUNS)
}

const SCENARIO_RUNS: &str = r#"
[defaults]
steps = 400
record_every = 25
trace = [12]

[[runs]]
name = "d-aimd"
algorithm = "deterministic"

[[runs]]
name = "s-aimd"
algorithm = "stochastic"
seed = 3
delay = 2

[[runs]]
name = "classic"
algorithm = "classic"
delay = 3
population = { leave = [{ step = 100, agents = [1, 2, 12] }], join = [{ step = 250, agents = [1] }] }
"#;

struct Dirs {
    _tmp: tempfile::TempDir,
    scenario: PathBuf,
    keys: PathBuf,
    root: PathBuf,
}

/// A scenario (`scenario_text()` with `steps` steps), its keys and its `aimd-cli run` results in
/// `root/sim`.
fn setup(steps: u64) -> Dirs {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().to_path_buf();
    let scenario = root.join("mqtt.toml");
    std::fs::write(
        &scenario,
        scenario_text().replace("steps = 400", &format!("steps = {steps}")),
    )
    .unwrap();
    let keys = root.join("keys");
    run_ok(&["keygen", "--out", keys.to_str().unwrap(), "--agents", "0..30"]);
    run_ok(&[
        "run",
        scenario.to_str().unwrap(),
        "--out",
        root.join("sim").to_str().unwrap(),
        "--quiet",
    ]);
    Dirs {
        _tmp: tmp,
        scenario,
        keys,
        root,
    }
}

fn broker() -> Mosquitto {
    Mosquitto::start("").unwrap_or_else(|e| panic!("cannot start a broker for the test: {e}"))
}

/// The arguments of both sides for `broker`, then `extra`.
fn over(broker: &Mosquitto, extra: &[&str]) -> Vec<String> {
    let mut a: Vec<String> = ["--transport", "mqtt", "--broker"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    a.push(format!("127.0.0.1:{}", broker.port()));
    a.extend(extra.iter().map(|s| s.to_string()));
    a
}

fn strs(v: &[String]) -> Vec<&str> {
    v.iter().map(String::as_str).collect()
}

/// `aimd-cli agents` for every agent of `d` through `net`, writing into `out`.
fn agents(d: &Dirs, net: &[String], out: &Path) -> Command {
    let mut c = Command::new(bin());
    c.args(["agents", d.scenario.to_str().unwrap(), "--keys"])
        .arg(d.keys.join("agents"))
        .args(["--out", out.to_str().unwrap(), "--quiet", "--resend-after", "50ms"])
        .args(net)
        .stdout(Stdio::null());
    c
}

fn serve_args<'a>(d: &'a Dirs, cu: &'a Path) -> Vec<&'a str> {
    vec![
        d.scenario.to_str().unwrap(),
        "--keys",
        d.keys.to_str().unwrap(),
        "--out",
        cu.to_str().unwrap(),
        "--quiet",
        "--resend-after",
        "50ms",
    ]
}

#[test]
fn lockstep_through_the_broker_writes_the_files_of_aimd_cli_run() {
    let d = setup(400);
    let b = broker();
    let (cu, out) = (d.root.join("cu"), d.root.join("agents"));
    let net = over(&b, &[]);
    let mut args = serve_args(&d, &cu);
    args.extend(strs(&net));
    let served = serve(&args);
    assert!(
        served
            .listening
            .starts_with(&format!("mqtt 127.0.0.1:{} topic aimd", b.port())),
        "{}",
        served.listening
    );
    let mut reaper = Reaper(vec![served.child]);
    let host = agents(&d, &net, &out).output().unwrap();
    assert!(
        host.status.success(),
        "agents: {}",
        String::from_utf8_lossy(&host.stderr)
    );
    let status = reaper.0[0].wait().unwrap();
    assert!(status.success(), "serve exited with {status}");
    let runs = ["d-aimd", "s-aimd", "classic"];
    same_files(&d.root.join("sim"), &out, &runs);
    for run in runs {
        let s = json(&cu.join(run).join("summary.json"));
        assert_eq!(s["complete"], true, "{run}");
        assert!(s["transport"].as_str().unwrap().starts_with("mqtt "), "{s}");
    }
    // One bits frame per step for every agent, which the broker fans out (the counters of
    // the first run: the others add to them).
    let s = json(&cu.join("d-aimd/summary.json"));
    assert!(s["live"]["frames_sent"].as_u64().unwrap() < 400 + 4 * 30, "{s}");
    // The comparison can fail: another run's files differ.
    assert_ne!(
        read(&d.root.join("sim/d-aimd/agents.csv")),
        read(&out.join("s-aimd/agents.csv"))
    );
}

#[test]
fn a_broker_restart_mid_run_is_not_taken_for_agents_leaving() {
    let d = setup(1500);
    let mut b = broker();
    let (cu, out) = (d.root.join("cu"), d.root.join("agents"));
    let net = over(&b, &["--run", "d-aimd"]);
    let mut args = serve_args(&d, &cu);
    args.extend(["--metrics", "127.0.0.1:0", "--agent-timeout", "1s"]);
    args.extend(strs(&net));
    let served = serve(&args);
    let m = served.metrics.clone().unwrap();
    let mut reaper = Reaper(vec![served.child]);
    reaper
        .0
        .push(agents(&d, &net, &out).stderr(Stdio::piped()).spawn().unwrap());
    until("step 200", || metric(&m, "aimd_step").is_some_and(|k| k >= 200));
    b.stop();
    let stopped_at = metric(&m, "aimd_step").unwrap();
    // Down for longer than --agent-timeout: what the outage must not turn into leaves.
    std::thread::sleep(Duration::from_millis(1800));
    let now = metric(&m, "aimd_step");
    assert!(
        now.is_some_and(|k| k <= stopped_at + 1),
        "at step {now:?} (from {stopped_at}): the control unit stepped on, or ended, without the broker"
    );
    b.restart().unwrap();
    let status = reaper.0[0].wait().unwrap();
    assert!(status.success(), "serve: {status}");
    let host = reaper.0.remove(1).wait_with_output().unwrap();
    assert!(
        host.status.success(),
        "agents: {}",
        String::from_utf8_lossy(&host.stderr)
    );
    same_files(&d.root.join("sim"), &out, &["d-aimd"]);
    let s = json(&cu.join("d-aimd/summary.json"));
    assert_eq!(
        (&s["live"]["timeouts"], &s["live"]["leaves"]),
        (&0.into(), &0.into()),
        "{s}"
    );
    assert!(stopped_at < 1500, "the broker was stopped mid-run");
}

#[test]
fn a_broker_gone_for_good_stops_both_sides_naming_it_and_writes_no_results() {
    let d = setup(3000);
    let mut b = broker();
    let (cu, out) = (d.root.join("cu"), d.root.join("agents"));
    let net = over(&b, &["--run", "d-aimd", "--broker-timeout", "2s"]);
    let mut args = serve_args(&d, &cu);
    args.extend(["--metrics", "127.0.0.1:0"]);
    args.extend(strs(&net));
    let served = serve(&args);
    let (m, rest) = (served.metrics.clone().unwrap(), served.rest.clone());
    let mut reaper = Reaper(vec![served.child]);
    reaper
        .0
        .push(agents(&d, &net, &out).stderr(Stdio::piped()).spawn().unwrap());
    until("step 100", || metric(&m, "aimd_step").is_some_and(|k| k >= 100));
    let gone = Instant::now();
    b.stop();
    let status = reaper.0[0].wait().unwrap();
    let host = reaper.0.remove(1).wait_with_output().unwrap();
    assert!(gone.elapsed() < Duration::from_secs(30), "both sides gave up in time");
    assert_eq!(status.code(), Some(1), "serve");
    let port = format!("MQTT broker 127.0.0.1:{}", b.port());
    until("serve's message", || {
        let said = rest.lock().unwrap().join("\n");
        said.contains(&port) && said.contains("out of reach")
    });
    let err = String::from_utf8_lossy(&host.stderr);
    assert_eq!(host.status.code(), Some(1), "agents: {err}");
    assert!(
        err.contains(&port) && err.contains("out of reach"),
        "agents said: {err}"
    );
    // No results at all rather than a run that mixes two kinds of steps.
    assert!(!cu.join("d-aimd/summary.json").exists());
    assert!(!out.join("d-aimd/summary.json").exists());
}

/// Another client of the broker: it reads every agent's reports and forges frames.
struct Forger {
    spy: Mqtt,
    as_agent_5: Mqtt,
    sent: [u64; 5],
    /// Every frame seen or sent: each genuine one is forged once, and the spy, which reads
    /// the forger's own frames too, does not forge from those.
    seen: std::collections::HashSet<Vec<u8>>,
}

impl Forger {
    fn connect(b: &Mosquitto) -> Self {
        let mut broker = Broker::new("127.0.0.1", b.port());
        broker.client_id = "forger".into();
        Self {
            spy: Mqtt::connect(broker.clone(), Role::Control).unwrap(),
            as_agent_5: Mqtt::connect(broker, Role::Agents(5..6)).unwrap(),
            sent: [0; 5],
            seen: Default::default(),
        }
    }

    /// One round: the reports published since the last, each forged four ways, and bits.
    fn round(&mut self) {
        let mut seen = Batch::new();
        self.spy
            .recv(&mut seen, Instant::now() + Duration::from_millis(5))
            .unwrap();
        let mut as_5 = Batch::new();
        let mut bits = Batch::new();
        for item in seen.items() {
            let bytes = seen.bytes(item);
            if !self.seen.insert(bytes.to_vec()) {
                continue;
            }
            let Ok(f) = Frame::decode(bytes) else { continue };
            let h = f.header;
            if h.kind != Kind::Report {
                continue;
            }
            if h.agent == 5 {
                // Agent 5's report again (a replay), and with a demand changed (its tag fails).
                as_5.push(0, Peer::Control, bytes);
                let mut changed = bytes.to_vec();
                changed[30] ^= 0x40;
                as_5.push(0, Peer::Control, &changed);
                self.seen.insert(changed);
                self.sent[0] += 1;
                self.sent[1] += 1;
            } else if h.agent == 7 {
                // Agent 7's genuine report on agent 5's topic.
                as_5.push(0, Peer::Control, bytes);
                self.sent[2] += 1;
                // Bits of this step signed with a key that is not the control unit's.
                let mut w = Writer::new();
                w.bits(h.session, h.step, &[true, true, true]);
                Signing::from_secret(&Secret::from_bytes([9; 32])).append(w.buffer());
                bits.push(0, Peer::Everyone, w.as_slice());
                // And a message longer than any frame.
                bits.push(0, Peer::Everyone, &[0xAB; 1600]);
                self.sent[3] += 1;
                self.sent[4] += 1;
            }
        }
        self.as_agent_5.send(&as_5).unwrap();
        self.spy.send(&bits).unwrap();
    }
}

#[test]
fn frames_forged_by_another_client_of_the_broker_are_rejected_and_counted() {
    let d = setup(400);
    let b = broker();
    let (cu, out) = (d.root.join("cu"), d.root.join("agents"));
    let net = over(&b, &["--run", "d-aimd"]);
    let mut args = serve_args(&d, &cu);
    args.extend(strs(&net));
    let served = serve(&args);
    let mut reaper = Reaper(vec![served.child]);
    let mut forger = Forger::connect(&b);
    let done = Arc::new(AtomicBool::new(false));
    let host = {
        let mut c = agents(&d, &net, &out);
        let done = done.clone();
        std::thread::spawn(move || {
            let o = c.output().unwrap();
            done.store(true, Ordering::Relaxed);
            o
        })
    };
    while !done.load(Ordering::Relaxed) {
        forger.round();
    }
    let host = host.join().unwrap();
    assert!(
        host.status.success(),
        "agents: {}",
        String::from_utf8_lossy(&host.stderr)
    );
    assert!(reaper.0[0].wait().unwrap().success());
    same_files(&d.root.join("sim"), &out, &["d-aimd"]);
    let [replayed, changed, moved, signed, long] = forger.sent;
    assert!(
        replayed > 100 && moved > 100,
        "the forger saw the run: {:?}",
        forger.sent
    );
    let cu_rejected = &json(&cu.join("d-aimd/summary.json"))["live"]["frames_rejected"];
    let n = |v: &serde_json::Value, k: &str| v[k].as_u64().unwrap();
    // Every forgery that arrived is counted; at least the ones sent before the last step.
    let within = |got: u64, sent: u64, what: &str| {
        assert!(
            got >= sent * 9 / 10 && got <= sent + 400,
            "{what}: {got} counted, {sent} sent"
        );
    };
    within(n(cu_rejected, "bad_auth"), changed, "changed reports (bad_auth)");
    within(
        n(cu_rejected, "garbage"),
        moved,
        "reports on another agent's topic (garbage)",
    );
    assert!(n(cu_rejected, "replay") >= replayed * 9 / 10, "{cu_rejected}");
    // Every agent receives every forged broadcast.
    let host_rejected = &json(&out.join("d-aimd/live.json"))["frames_rejected"];
    eprintln!(
        "control unit: {cu_rejected}\nagents: {host_rejected}\nsent: {:?}",
        forger.sent
    );
    within(
        n(host_rejected, "oversized") / 30,
        long,
        "long messages at each agent (oversized)",
    );
    // Forged bits of the step the agents wait for fail their signature check; those that
    // come after the step's genuine bits are an old step's, dropped before any check.
    let bits_rejected = n(host_rejected, "bad_auth") + n(host_rejected, "replay") + n(host_rejected, "unexpected");
    assert!(
        bits_rejected / 30 >= signed * 9 / 10,
        "forged bits at each agent: {host_rejected}"
    );
    assert!(n(host_rejected, "bad_auth") > 0, "{host_rejected}");
}

/// A CA, a certificate of 127.0.0.1 signed by it, and another CA, made with openssl in `dir`.
fn certificates(dir: &Path) {
    let sh = |script: &str| {
        let o = Command::new("sh")
            .arg("-c")
            .arg(script)
            .current_dir(dir)
            .output()
            .unwrap();
        assert!(o.status.success(), "{script}: {}", String::from_utf8_lossy(&o.stderr));
    };
    let ec = "-newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes";
    sh(&format!(
        "openssl req -x509 {ec} -keyout ca.key -out ca.pem -days 2 -subj /CN=aimd-test-ca"
    ));
    sh(&format!(
        "openssl req {ec} -keyout server.key -out server.csr -subj /CN=localhost"
    ));
    sh("printf 'subjectAltName=IP:127.0.0.1,DNS:localhost\\n' > san.ext && \
        openssl x509 -req -in server.csr -CA ca.pem -CAkey ca.key -CAcreateserial -out server.pem -days 2 \
        -extfile san.ext");
    sh(&format!(
        "openssl req -x509 {ec} -keyout other.key -out other.pem -days 2 -subj /CN=another-ca"
    ));
    sh("mosquitto_passwd -b -c passwd aimd s3cret-pass");
}

fn secret_file(path: &Path, text: &str, mode: u32) {
    use std::os::unix::fs::PermissionsExt;
    std::fs::write(path, text).unwrap();
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(mode)).unwrap();
}

#[test]
fn tls_and_a_password_are_passed_through_to_the_broker() {
    let d = setup(150);
    let t = d.root.join("tls");
    std::fs::create_dir(&t).unwrap();
    certificates(&t);
    let p = |f: &str| t.join(f).display().to_string();
    let b = Mosquitto::start(&format!(
        "cafile {}\ncertfile {}\nkeyfile {}\npassword_file {}\nallow_anonymous false\n",
        p("ca.pem"),
        p("server.pem"),
        p("server.key"),
        p("passwd")
    ))
    .unwrap();
    secret_file(&t.join("pw"), "s3cret-pass\n", 0o600);
    secret_file(&t.join("wrong"), "not-it\n", 0o600);
    secret_file(&t.join("open"), "s3cret-pass\n", 0o644);
    let login = |ca: &str, pw: &str| {
        over(
            &b,
            &[
                "--run",
                "d-aimd",
                "--broker-ca",
                ca,
                "--broker-user",
                "aimd",
                "--broker-password-file",
                pw,
                "--broker-timeout",
                "5s",
            ],
        )
    };
    let (cu, out) = (d.root.join("cu"), d.root.join("agents"));
    let net = login(&p("ca.pem"), &p("pw"));
    let mut args = serve_args(&d, &cu);
    args.extend(strs(&net));
    let served = serve(&args);
    let mut reaper = Reaper(vec![served.child]);
    let host = agents(&d, &net, &out).output().unwrap();
    assert!(
        host.status.success(),
        "agents: {}",
        String::from_utf8_lossy(&host.stderr)
    );
    assert!(reaper.0[0].wait().unwrap().success());
    same_files(&d.root.join("sim"), &out, &["d-aimd"]);
    // What goes wrong is said at the start.
    let refused = |net: Vec<String>, status: i32, says: &[&str]| {
        let o = agents(&d, &net, &d.root.join("nothing")).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(status), "{err}");
        for s in says {
            assert!(err.contains(s), "{s:?} not in: {err}");
        }
    };
    refused(
        login(&p("ca.pem"), &p("wrong")),
        1,
        &["refused the connection", "--broker-password-file"],
    );
    refused(
        login(&p("other.pem"), &p("pw")),
        1,
        &["MQTT broker 127.0.0.1", "certificate"],
    );
    refused(login(&p("ca.pem"), &p("open")), 2, &["open", "0644", "chmod 600"]);
    refused(over(&b, &["--broker-cert", &p("server.pem")]), 2, &["--broker-key"]);
    let mut udp = vec![
        "--connect".to_string(),
        "127.0.0.1:9".into(),
        "--broker-user".into(),
        "x".into(),
    ];
    udp.extend(["--run".into(), "d-aimd".into()]);
    refused(udp, 2, &["--broker-user is for --transport mqtt"]);
}
