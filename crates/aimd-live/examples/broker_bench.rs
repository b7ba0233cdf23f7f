//! The broadcast through an MQTT broker, measured (docs/live.md, "Through a broker,
//! measured"): a Mosquitto of its own on a loopback port, `n` agents' connections
//! subscribed to the session's bits topic (the transport of `aimd-cli agents --transport
//! mqtt`, one connection per agent, all in this process), and the control unit's connection
//! publishing frame-sized messages (93 bytes: a bits frame of up to 8 resources) to it.
//!
//! For each `n` it prints the time to connect and subscribe every agent, the end-to-end
//! latency of one broadcast (publish to each agent's arrival: median over the agents, 99th
//! percentile and the last one, each the median of `AIMD_BENCH_ROUNDS` rounds of 10
//! broadcasts), and the publish rate of a burst of back-to-back broadcasts: broadcasts per
//! second until the last copy arrived, and the copies (deliveries) per second that makes.
//!
//! ```text
//! cargo run --release -p aimd-live --features mqtt --example broker_bench [N ...]
//! ```
//!
//! Sizes default to 100, 1,000 and 10,000; `AIMD_BENCH_ROUNDS` (default 5). Each connection
//! is a file descriptor on both sides: the harness raises this process's limit on open
//! files to its hard limit (the broker it starts inherits it) and stops, naming both, when
//! that is too few. Needs `mosquitto` (`bash scripts/mqtt-deps.sh`).

use aimd_live::mosquitto::Mosquitto;
use aimd_live::transport::mqtt::{Broker, Role, Topics};
use aimd_live::transport::{Batch, Mqtt, Peer, Transport};
use std::time::{Duration, Instant};

/// Bytes of a bits frame (docs/protocol.md: 28 of header, 1 of bits, 64 of signature).
const FRAME: usize = 93;
/// Broadcasts per latency round.
const PINGS: usize = 10;

fn main() {
    let sizes: Vec<usize> = std::env::args()
        .skip(1)
        .map(|a| {
            a.parse()
                .unwrap_or_else(|_| fail(&format!("not a number of agents: {a:?}")))
        })
        .collect();
    let sizes = if sizes.is_empty() {
        vec![100, 1_000, 10_000]
    } else {
        sizes
    };
    let rounds: usize = std::env::var("AIMD_BENCH_ROUNDS")
        .ok()
        .and_then(|r| r.parse().ok())
        .unwrap_or(5);
    let largest = sizes.iter().copied().max().unwrap_or(0);
    raise_open_files(largest as u64 + 256);
    // Every copy is queued for a slow subscriber rather than dropped, so that a burst
    // measures the broker's rate and a copy missing is a real loss.
    let broker =
        Mosquitto::start("max_connections -1\nmax_queued_messages 0\n").unwrap_or_else(|e| fail(&e.to_string()));
    println!(
        "| agents | connect s | latency median ms | p99 ms | last ms | burst | broadcasts/s | deliveries/s | delivered |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for &n in &sizes {
        let row = measure(&broker, n, rounds);
        println!(
            "| {n} | {:.2} | {:.2} | {:.2} | {:.2} | {} | {:.1} | {:.0} | {:.4} |",
            row.connect_s,
            row.median_ms,
            row.p99_ms,
            row.last_ms,
            row.burst,
            row.broadcasts_per_s,
            row.deliveries_per_s,
            row.delivered
        );
    }
}

struct Row {
    connect_s: f64,
    median_ms: f64,
    p99_ms: f64,
    last_ms: f64,
    burst: usize,
    broadcasts_per_s: f64,
    deliveries_per_s: f64,
    delivered: f64,
}

fn fail(why: &str) -> ! {
    eprintln!("broker_bench: {why}");
    std::process::exit(2)
}

/// Each connection is a descriptor here and one in the broker (which inherits this limit).
fn raise_open_files(need: u64) {
    use rustix::process::{Resource, getrlimit, setrlimit};
    let mut limit = getrlimit(Resource::Nofile);
    let hard = limit.maximum.unwrap_or(u64::MAX);
    if limit.current.is_some_and(|c| c < need) {
        limit.current = Some(hard.min(need.max(limit.current.unwrap_or(0))));
        if let Err(e) = setrlimit(Resource::Nofile, limit) {
            fail(&format!("cannot raise the limit on open files to {need}: {e}"));
        }
    }
    if hard < need {
        fail(&format!(
            "{need} open files needed, the hard limit is {hard}: raise it (ulimit -Hn, as root) or ask for fewer agents"
        ));
    }
}

fn broker_for(port: u16, root: &str) -> Broker {
    let mut b = Broker::new("127.0.0.1", port);
    b.topics = Topics::new(root).expect("a valid root");
    // Thousands of connections at once may wait on the listen backlog.
    b.timeout = Duration::from_secs(300);
    b.keep_alive = Duration::from_secs(60);
    b
}

fn measure(broker: &Mosquitto, n: usize, rounds: usize) -> Row {
    let root = format!("bench{n}");
    let t = Instant::now();
    let mut agents = Mqtt::connect(broker_for(broker.port(), &root), Role::Agents(0..n as u32))
        .unwrap_or_else(|e| fail(&format!("{n} agents: {e}")));
    let connect_s = t.elapsed().as_secs_f64();
    let mut control = Mqtt::connect(broker_for(broker.port(), &root), Role::Control)
        .unwrap_or_else(|e| fail(&format!("the control unit: {e}")));
    let epoch = Instant::now();
    let mut seq = 0u64;
    // A subscription is in place once the broker has acknowledged it, which the transport
    // waits for; a first broadcast makes sure every route is warm.
    broadcast(
        &mut control,
        &mut agents,
        n,
        epoch,
        &mut seq,
        1,
        Duration::from_secs(60),
    );
    let (mut medians, mut p99s, mut lasts, mut rates, mut delivered) = (vec![], vec![], vec![], vec![], vec![]);
    let burst = (200_000 / n).clamp(10, 2_000);
    for _ in 0..rounds {
        for _ in 0..PINGS {
            let mut lat = broadcast(
                &mut control,
                &mut agents,
                n,
                epoch,
                &mut seq,
                1,
                Duration::from_secs(30),
            )
            .latencies;
            lat.sort_by(f64::total_cmp);
            if lat.is_empty() {
                continue;
            }
            medians.push(lat[lat.len() / 2]);
            p99s.push(lat[(lat.len() * 99 / 100).min(lat.len() - 1)]);
            lasts.push(lat[lat.len() - 1]);
        }
        let b = broadcast(
            &mut control,
            &mut agents,
            n,
            epoch,
            &mut seq,
            burst,
            Duration::from_secs(120),
        );
        rates.push(burst as f64 / b.seconds);
        delivered.push(b.latencies.len() as f64 / (burst * n) as f64);
    }
    let rate = median(&mut rates);
    Row {
        connect_s,
        median_ms: median(&mut medians) * 1e3,
        p99_ms: median(&mut p99s) * 1e3,
        last_ms: median(&mut lasts) * 1e3,
        burst,
        broadcasts_per_s: rate,
        deliveries_per_s: rate * n as f64,
        delivered: median(&mut delivered),
    }
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

struct Broadcast {
    /// Seconds from each copy's publication to its arrival.
    latencies: Vec<f64>,
    /// From the first publication to the last arrival (or the timeout).
    seconds: f64,
}

/// Publishes `count` broadcasts back to back and waits until each of the `n` agents has
/// every one (or `timeout`); a copy of an earlier broadcast that arrives late is ignored.
fn broadcast(
    control: &mut Mqtt,
    agents: &mut Mqtt,
    n: usize,
    epoch: Instant,
    seq: &mut u64,
    count: usize,
    timeout: Duration,
) -> Broadcast {
    let first = *seq;
    let mut out = Batch::new();
    let start = Instant::now();
    for _ in 0..count {
        let mut frame = [0u8; FRAME];
        frame[..8].copy_from_slice(&seq.to_be_bytes());
        let sent = u64::try_from(epoch.elapsed().as_nanos()).unwrap_or(u64::MAX);
        frame[8..16].copy_from_slice(&sent.to_be_bytes());
        out.clear();
        out.push(0, Peer::Everyone, &frame);
        control.send(&out).unwrap_or_else(|e| fail(&e.to_string()));
        *seq += 1;
    }
    let want = count * n;
    let mut latencies = Vec::with_capacity(want);
    let deadline = start + timeout;
    let mut got = Batch::new();
    while latencies.len() < want && Instant::now() < deadline {
        got.clear();
        agents.recv(&mut got, deadline).unwrap_or_else(|e| fail(&e.to_string()));
        let now = u64::try_from(epoch.elapsed().as_nanos()).unwrap_or(u64::MAX);
        for item in got.items() {
            let bytes = got.bytes(item);
            if bytes.len() != FRAME {
                continue;
            }
            let s = u64::from_be_bytes(bytes[..8].try_into().expect("8"));
            if s < first {
                continue;
            }
            let sent = u64::from_be_bytes(bytes[8..16].try_into().expect("8"));
            latencies.push(now.saturating_sub(sent) as f64 * 1e-9);
        }
    }
    let seconds = start.elapsed().as_secs_f64();
    Broadcast { latencies, seconds }
}
