//! Periodic mode over loopback UDP: the control unit steps on a clock, each of 20 agents
//! (its own socket, key and engine, on its own thread) loses a fixed share of the frames it
//! receives; the run completes and the loss the agents measured is the loss injected (plus
//! frames that came late). The distance of their averages to `x*` is printed beside the
//! band of the simulator's independent loss at that rate (mean +- 3 standard deviations
//! over 10 seeds) and asserted to lie between the perfect channel's band and twice the
//! lossy band's top: a lost frame loses all `m` bits of a step together, which the
//! simulator's independent loss does not model (docs/live.md, "Periodic mode, measured").

use aimd_core::{Algorithm, Channel, Loss, RunConfig, Scenario, optimum::solve, simulate};
use aimd_live::auth::report_key;
use aimd_live::frame::Mode;
use aimd_live::host::{Agent, Connect, Timing};
use aimd_live::keyfiles::ControlKeys;
use aimd_live::transport::{Lossy, Transport, Udp};
use aimd_live::{ControlService, Counters, ServiceConfig, run_params};
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

const N: usize = 20;
const STEPS: u64 = 1000;

fn scenario() -> Arc<Scenario> {
    Arc::new(Scenario::paper_scaled(N, 3).unwrap())
}

/// The mean over resources of `sum_i |xbar_ij - x*_ij| / sum_i x*_ij`.
fn distance(average: &[f64], x: &[f64]) -> f64 {
    let m = average.len() / N;
    (0..m)
        .map(|j| {
            let (a, o) = (&average[j * N..(j + 1) * N], &x[j * N..(j + 1) * N]);
            a.iter().zip(o).map(|(a, o)| (a - o).abs()).sum::<f64>() / o.iter().sum::<f64>()
        })
        .sum::<f64>()
        / m as f64
}

fn band(s: &Arc<Scenario>, p: f64, x: &[f64]) -> (f64, f64) {
    let d: Vec<f64> = (0..10)
        .map(|seed| {
            let mut c = RunConfig::new(Algorithm::Deterministic, STEPS);
            c.optimum = None;
            c.seed = seed;
            c.channel = Channel {
                loss: Loss::Independent { p },
                ..Channel::default()
            };
            distance(&simulate(s, &c).unwrap().average, x)
        })
        .collect();
    let mean = d.iter().sum::<f64>() / d.len() as f64;
    let sd = (d.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (d.len() - 1) as f64).sqrt();
    (mean - 3.0 * sd, mean + 3.0 * sd)
}

#[test]
fn a_lossy_periodic_run_completes_and_its_distance_is_that_of_a_lossy_channel() {
    let s = scenario();
    let keys = ControlKeys::generate().unwrap();
    let mut c = RunConfig::new(Algorithm::Deterministic, STEPS);
    c.optimum = None;
    let udp = Udp::bind("127.0.0.1:0".parse().unwrap(), 1).unwrap();
    let addr = udp.local_addr(0);
    let cfg = ServiceConfig {
        params: run_params(&s, &c, 0, Mode::Periodic { period_us: 8_000 }).unwrap(),
        resources: s.resources().to_vec(),
        policy: c.control.clone(),
        record_every: 100,
        expect: N,
        start_timeout: Duration::from_secs(30),
        agent_timeout: Duration::from_secs(5),
        resend_after: Duration::from_millis(50),
    };
    let mut svc = ControlService::new(
        cfg,
        ControlKeys::read_from(&keys),
        Box::new(udp),
        Arc::new(Counters::default()),
    )
    .unwrap();
    let cu = std::thread::spawn(move || svc.run(&|| false).unwrap());
    let loss = 0.25;
    let agents: Vec<_> = (0..N as u32)
        .map(|id| {
            let key = report_key(&keys.master, id);
            let public = keys.signing.public();
            let held = s.agents().clone();
            std::thread::spawn(move || {
                let udp = Udp::bind("127.0.0.1:0".parse().unwrap(), 1).unwrap();
                let lossy: Box<dyn Transport> =
                    Box::new(Lossy::new(Box::new(udp), loss, 100 + u64::from(id)).receiving_only());
                let to = Connect {
                    control: addr,
                    bind: "127.0.0.1:0".parse().unwrap(),
                    id,
                    key: &key,
                    public,
                    timing: Timing::default(),
                };
                let mut a =
                    Agent::connect_over(to, lossy, Box::new(move |_| Ok(held.clone())), Arc::new(|| false)).unwrap();
                assert!(a.run(|_, _| {}).unwrap(), "agent {id}: the run completed");
                let missed = a.counters().bits_missed.load(Ordering::Relaxed);
                (a.average().to_vec(), missed)
            })
        })
        .collect();
    let mut average = vec![0.0; N * 3];
    let mut missed = 0;
    for (i, h) in agents.into_iter().enumerate() {
        let (avg, miss) = h.join().unwrap();
        for j in 0..3 {
            average[j * N + i] = avg[j];
        }
        missed += miss;
    }
    let outcome = cu.join().unwrap();
    assert!(outcome.complete);
    let rate = missed as f64 / (N as f64 * STEPS as f64);
    assert!(
        rate >= loss * 0.9 && rate < loss + 0.15,
        "measured loss {rate} against {loss} injected"
    );
    compare(&s, &average, rate);
}

/// The live averages' distance to `x*` against the simulator's bands.
fn compare(s: &Arc<Scenario>, average: &[f64], rate: f64) {
    let x = solve(s, aimd_core::OptimumMethod::Auto).unwrap().x;
    let live = distance(average, &x);
    let (lo, hi) = band(s, rate, &x);
    let (_, perfect_hi) = band(s, 0.0, &x);
    eprintln!(
        "periodic: loss {rate:.3}, live distance {live:.4}, band [{lo:.4}, {hi:.4}], perfect channel up to {perfect_hi:.4}"
    );
    assert!(
        live > perfect_hi,
        "live distance {live}: no worse than a perfect channel's ({perfect_hi}) with a quarter lost?"
    );
    assert!(
        live < 2.0 * hi,
        "live distance {live} against the lossy band [{lo}, {hi}]"
    );
}
