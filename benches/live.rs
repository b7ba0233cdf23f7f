//! The live protocol in lockstep over loopback UDP (docs/live.md): steps per second for 100,
//! 1,000 and 10,000 agents hosted in one fleet (one socket and one key per agent, one
//! engine, the bits frame verified once per step), the control unit in another thread of
//! the same process; beside it, in the same run, the bare UDP floor (the same datagrams and
//! fan-out through the same transport, no AIMD work and no cryptography); the per-step
//! breakdown (sign, verify, HMAC, AIMD update, sockets) and the bytes on the wire per step.
//!
//! `cargo bench --bench live` (release). `AIMD_BENCH_ROUNDS` rounds (default 5) alternate
//! the live run and the floor at each size; medians and ranges over rounds.
//! `AIMD_BENCH_SMOKE=1` runs tiny sizes once (a check that it works, no numbers).

use aimd::{Algorithm, BitSource, Engine, Exchange, RunConfig, Scenario, Simulation, total_demand};
use aimd_live::auth::{Secret, Signing, Tagger, report_key};
use aimd_live::frame::{Mode, Writer};
use aimd_live::host::{FleetSource, Timing};
use aimd_live::keyfiles::ControlKeys;
use aimd_live::transport::{Batch, Peer, Transport, Udp};
use aimd_live::{ControlService, Counters, Fleet, ServiceConfig, run_params};
use std::ops::ControlFlow;
use std::sync::atomic::Ordering::Relaxed;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

fn steps_for(n: usize) -> u64 {
    if smoke() {
        5
    } else {
        (200_000 / n as u64).clamp(50, 1_000)
    }
}

fn smoke() -> bool {
    std::env::var_os("AIMD_BENCH_SMOKE").is_some()
}

fn local() -> std::net::SocketAddr {
    "127.0.0.1:0".parse().unwrap()
}

/// One live lockstep run of `n` agents: (steps per second, bytes on the wire per step).
fn live(n: usize) -> (f64, f64) {
    let s = Arc::new(Scenario::paper_scaled(n, 1).unwrap());
    let steps = steps_for(n);
    let mut c = RunConfig::new(Algorithm::Deterministic, steps);
    c.optimum = None;
    c.record_every = steps;
    c.threads = Some(1);
    let keys = ControlKeys::generate().unwrap();
    let udp = Udp::bind(local(), 1).unwrap();
    let addr = udp.local_addr(0);
    let cfg = ServiceConfig {
        params: run_params(&s, &c, 0, Mode::Lockstep).unwrap(),
        resources: s.resources().to_vec(),
        policy: c.control.clone(),
        capacity: c.capacity.clone(),
        record_every: steps,
        expect: n,
        start_timeout: Duration::from_secs(120),
        agent_timeout: Duration::from_secs(60),
        resend_after: Duration::from_millis(500),
    };
    let cu_counters = Arc::new(Counters::default());
    let mut svc = ControlService::new(cfg, ControlKeys::read_from(&keys), Box::new(udp), cu_counters.clone()).unwrap();
    let cu = std::thread::spawn(move || svc.run(&|| false).unwrap());
    let secrets: Vec<Secret> = (0..n as u32).map(|a| report_key(&keys.master, a)).collect();
    let refs: Vec<&Secret> = secrets.iter().collect();
    let timing = Timing {
        resend_after: Duration::from_millis(500),
        rejoin_after: Duration::from_secs(30),
        join_timeout: Duration::from_secs(120),
    };
    let host = Udp::bind(local(), n).unwrap();
    let mut fleet = Fleet::new(
        Box::new(host),
        addr,
        0,
        &refs,
        keys.signing.public(),
        timing,
        Arc::new(|| false),
    );
    fleet.join().unwrap();
    let host_counters = fleet.counters.clone();
    let fleet = Arc::new(Mutex::new(fleet));
    let sim = Simulation::new(s.clone(), c).unwrap();
    // The steps' traffic only: the joins before, the end after are not per step.
    let on_wire = || cu_counters.bytes_out.load(Relaxed) + host_counters.bytes_out.load(Relaxed);
    let (start, before) = (Instant::now(), on_wire());
    let r = sim
        .run_remote(&mut (), 0..n, Box::new(FleetSource(fleet.clone())))
        .unwrap();
    let (secs, bytes) = (start.elapsed().as_secs_f64(), on_wire() - before);
    let now = Exchange {
        step: r.steps,
        agents: 0..n,
        demand: &r.demand,
        active: None,
    };
    fleet.lock().unwrap().finish(&now).unwrap();
    let outcome = cu.join().unwrap();
    assert!(outcome.complete);
    (steps as f64 / secs, bytes as f64 / steps as f64)
}

/// The bare UDP floor: per step the hub sends a 93-byte datagram to each of `n` sockets,
/// each answers with 85 bytes, through the same transport; steps per second.
fn floor(n: usize) -> f64 {
    let steps = steps_for(n);
    let mut hub = Udp::bind(local(), 1).unwrap();
    let mut many = Udp::bind(local(), n).unwrap();
    let hub_addr = Peer::Udp(hub.local_addr(0));
    let mut down = Batch::new();
    let at = down.push(0, Peer::Udp(many.local_addr(0)), &[7u8; 93]);
    for e in 1..n {
        down.push_again(0, Peer::Udp(many.local_addr(e)), at.clone());
    }
    let mut up = Batch::new();
    for e in 0..n {
        up.push(e as u32, hub_addr, &[9u8; 85]);
    }
    let (mut inbox, mut got) = (Batch::new(), vec![0u64; n]);
    let start = Instant::now();
    let far = || Instant::now() + Duration::from_secs(30);
    for k in 1..=steps {
        hub.send(&down).unwrap();
        let mut have = 0;
        while have < n {
            inbox.clear();
            many.recv(&mut inbox, far()).unwrap();
            for it in inbox.items() {
                let e = it.endpoint as usize;
                have += usize::from(got[e] < k);
                got[e] = k;
            }
        }
        many.send(&up).unwrap();
        let mut back = 0;
        while back < n {
            inbox.clear();
            hub.recv(&mut inbox, far()).unwrap();
            back += inbox.items().len();
        }
    }
    steps as f64 / start.elapsed().as_secs_f64()
}

/// Microseconds per step of each piece of work, `n` agents, measured alone.
fn breakdown(n: usize) -> [f64; 5] {
    let reps = if smoke() { 2 } else { 200 };
    let signing = Signing::from_secret(&Secret::from_bytes([1; 32]));
    let public = signing.public();
    let mut w = Writer::new();
    let time = |f: &mut dyn FnMut()| {
        let t = Instant::now();
        for _ in 0..reps {
            f();
        }
        t.elapsed().as_secs_f64() * 1e6 / reps as f64
    };
    let sign = time(&mut || {
        w.bits(1, 2, &[true, false, true]);
        signing.append(w.buffer());
    });
    let frame = w.as_slice().to_vec();
    let split = frame.len() - 64;
    let verify = time(&mut || assert!(public.check(&frame[..split], &frame[split..])));
    let taggers: Vec<Tagger> = (0..n as u32)
        .map(|a| Tagger::new(&report_key(&Secret::from_bytes([2; 32]), a)))
        .collect();
    let mut buf = Vec::with_capacity(128);
    let hmac = time(&mut || {
        for t in &taggers {
            buf.clear();
            buf.extend_from_slice(&[5u8; 53]);
            t.append(&mut buf);
            assert!(t.check(&buf[..53], &buf[53..]));
        }
    });
    let update = aimd_update(n, reps);
    [sign, verify, hmac, update, 1e6 / floor(n)]
}

/// One engine step of `n` agents with bits from outside, plus the control unit's totals.
fn aimd_update(n: usize, reps: usize) -> f64 {
    struct Alternate(u64);
    impl BitSource for Alternate {
        fn bits(&mut self, _: &Exchange<'_>, bits: &mut [bool]) -> aimd::Result<ControlFlow<()>> {
            self.0 += 1;
            bits.fill(self.0.is_multiple_of(3));
            Ok(ControlFlow::Continue(()))
        }
    }
    let s = Arc::new(Scenario::paper_scaled(n, 1).unwrap());
    let mut c = RunConfig::new(Algorithm::Deterministic, 1_000_000);
    c.threads = Some(1);
    let mut e = Engine::new_remote(s, &c, 0..n, Box::new(Alternate(0))).unwrap();
    let t = Instant::now();
    for _ in 0..reps {
        e.step().unwrap();
        for col in e.demand().chunks(n) {
            std::hint::black_box(total_demand(col));
        }
    }
    t.elapsed().as_secs_f64() * 1e6 / reps as f64
}

fn median_range(v: &mut [f64]) -> (f64, f64, f64) {
    v.sort_by(f64::total_cmp);
    (v[v.len() / 2], v[0], v[v.len() - 1])
}

fn main() {
    let rounds: usize = std::env::var("AIMD_BENCH_ROUNDS")
        .ok()
        .and_then(|r| r.parse().ok())
        .unwrap_or(5);
    let rounds = if smoke() { 1 } else { rounds.max(1) };
    let sizes: &[usize] = if smoke() { &[10, 50] } else { &[100, 1_000, 10_000] };
    println!(
        "agents | live steps/s: median [range] | floor steps/s: median [range] | live/floor (paired) | bytes/step"
    );
    for &n in sizes {
        let (mut l, mut f, mut ratio, mut bytes) = (Vec::new(), Vec::new(), Vec::new(), 0.0);
        for _ in 0..rounds {
            let (rate, b) = live(n);
            let fl = floor(n);
            l.push(rate);
            f.push(fl);
            ratio.push(rate / fl);
            bytes = b;
        }
        let (lm, ll, lh) = median_range(&mut l);
        let (fm, fl, fh) = median_range(&mut f);
        let (rm, rl, rh) = median_range(&mut ratio);
        println!(
            "{n} | {lm:.0} [{ll:.0}, {lh:.0}] | {fm:.0} [{fl:.0}, {fh:.0}] | {rm:.2} [{rl:.2}, {rh:.2}] | {bytes:.0}"
        );
    }
    println!(
        "agents | per step (us): sign | verify (once per host) | HMAC tag+check (every agent) | AIMD update + totals | sockets (floor)"
    );
    for &n in sizes {
        let [s, v, h, u, k] = breakdown(n);
        println!("{n} | {s:.1} | {v:.1} | {h:.1} | {u:.1} | {k:.1}");
    }
}
