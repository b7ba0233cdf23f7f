//! Periodic mode over loopback UDP: the control unit steps on a clock, each of 20 agents
//! (its own socket, key and engine, on its own thread) loses a fixed share of the frames it
//! receives; the run completes and the loss the agents measured is the loss injected (plus
//! frames that came late). A lost frame loses every bit of its step for that agent, which
//! is the simulator's per-step loss (`Loss::PerStep`): the distance of the live averages to
//! `x*` must lie in that channel's band at the measured rate (mean +- 4 standard deviations
//! over simulator seeds 0..20), a band that the held-out simulator seeds 20..40 must also
//! lie in. The period and the band were chosen on live runs whose loss shims drew from other
//! seeds (200..=600 in steps of 100) than this test's (100), and on simulator seeds 0..100
//! at loss rates 0.245 to 0.27; the numbers are in docs/live.md, "Periodic mode, measured".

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
/// The period: long enough that, on a loaded machine of two cores, few reports miss their
/// tick (a missed report leaves the agent's last demand in the totals, which the simulator
/// does not model).
const PERIOD_US: u64 = 20_000;
/// The seeds the band is made of, and the held-out ones that must lie in it.
const BAND_SEEDS: std::ops::Range<u64> = 0..20;
const HELD_OUT_SEEDS: std::ops::Range<u64> = 20..40;
/// The band's half-width in standard deviations.
const WIDTH: f64 = 4.0;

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

/// The distance to `x*` of the simulator's run of `seed` through `loss`.
fn simulated(s: &Arc<Scenario>, loss: &Loss, seed: u64, x: &[f64]) -> f64 {
    let mut c = RunConfig::new(Algorithm::Deterministic, STEPS);
    c.optimum = None;
    c.seed = seed;
    c.channel = Channel {
        loss: loss.clone(),
        ..Channel::default()
    };
    distance(&simulate(s, &c).unwrap().average, x)
}

/// Mean +- `WIDTH` standard deviations of the simulator's distances over `seeds`.
fn band(s: &Arc<Scenario>, loss: &Loss, x: &[f64], seeds: std::ops::Range<u64>) -> (f64, f64) {
    let d: Vec<f64> = seeds.map(|seed| simulated(s, loss, seed, x)).collect();
    let mean = d.iter().sum::<f64>() / d.len() as f64;
    let sd = (d.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (d.len() - 1) as f64).sqrt();
    (mean - WIDTH * sd, mean + WIDTH * sd)
}

#[test]
fn a_lossy_periodic_run_completes_within_the_band_of_the_simulators_per_step_loss() {
    let s = scenario();
    let keys = ControlKeys::generate().unwrap();
    let mut c = RunConfig::new(Algorithm::Deterministic, STEPS);
    c.optimum = None;
    let udp = Udp::bind("127.0.0.1:0".parse().unwrap(), 1).unwrap();
    let addr = udp.local_addr(0);
    let cfg = ServiceConfig {
        params: run_params(&s, &c, 0, Mode::Periodic { period_us: PERIOD_US }).unwrap(),
        resources: s.resources().to_vec(),
        policy: c.control.clone(),
        capacity: c.capacity.clone(),
        record_every: 100,
        expect: N,
        start_timeout: Duration::from_secs(30),
        agent_timeout: Duration::from_secs(5),
        resend_after: Duration::from_millis(50),
    };
    let counters = Arc::new(Counters::default());
    let mut svc = ControlService::new(cfg, ControlKeys::read_from(&keys), Box::new(udp), counters.clone()).unwrap();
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
    let stale = counters.reports_missing.load(Ordering::Relaxed) as f64 / (N as f64 * STEPS as f64);
    compare(&s, &average, rate, stale);
}

/// The live averages' distance to `x*` against the simulator's bands.
fn compare(s: &Arc<Scenario>, average: &[f64], rate: f64, stale: f64) {
    let x = solve(s, aimd_core::OptimumMethod::Auto).unwrap().x;
    let live = distance(average, &x);
    let per_step = Loss::PerStep { p: rate };
    let (lo, hi) = band(s, &per_step, &x, BAND_SEEDS);
    let (_, perfect_hi) = band(s, &Loss::None, &x, BAND_SEEDS);
    let (ilo, ihi) = band(s, &Loss::Independent { p: rate }, &x, BAND_SEEDS);
    eprintln!(
        "periodic: loss {rate:.3}, reports that missed their tick {stale:.3}, live distance {live:.4}; \
         per-step loss band [{lo:.4}, {hi:.4}], independent loss band [{ilo:.4}, {ihi:.4}], perfect channel \
         up to {perfect_hi:.4}"
    );
    for seed in HELD_OUT_SEEDS {
        let d = simulated(s, &per_step, seed, &x);
        assert!(
            (lo..=hi).contains(&d),
            "held-out simulator seed {seed}: distance {d} outside the band [{lo}, {hi}]"
        );
    }
    assert!(
        (lo..=hi).contains(&live),
        "live distance {live} outside the per-step loss band [{lo}, {hi}] at the measured loss {rate} \
         ({stale} of the reports missed their tick)"
    );
    assert!(
        live > perfect_hi,
        "live distance {live}: no worse than a perfect channel's ({perfect_hi}) with a quarter lost?"
    );
}
