//! The faulty channel: loss rates as configured, bursts as the Gilbert-Elliott chain says,
//! a per-step loss taking all of an agent's bits of a step together, the extreme cases
//! exact, and everything reproducible on any number of threads.

use aimd_core::{
    Algorithm, BitSource, Channel, Engine, Exchange, ExtraDelay, Loss, RunConfig, RunResult, Scenario, simulate,
};
use std::ops::ControlFlow;
use std::sync::Arc;

fn run(s: &Arc<Scenario>, algorithm: Algorithm, steps: u64, channel: Channel, threads: Option<usize>) -> RunResult {
    let mut c = RunConfig::new(algorithm, steps);
    c.channel = channel;
    c.threads = threads;
    c.seed = 11;
    c.optimum = None;
    simulate(s, &c).unwrap()
}

/// Bits the control unit sent, times the agents that could have heard them.
fn deliveries(r: &RunResult, n: usize) -> Vec<f64> {
    r.events.iter().map(|&e| (e * n as u64) as f64).collect()
}

#[test]
fn independent_loss_rate_is_as_configured() {
    let s = Arc::new(Scenario::paper(1).unwrap());
    for p in [0.1, 0.3, 0.5] {
        let r = run(
            &s,
            Algorithm::Deterministic,
            5_000,
            Channel {
                loss: Loss::Independent { p },
                ..Channel::default()
            },
            None,
        );
        // With delay 1 the last event sent is never delivered, so allow one step's worth.
        for (j, sent) in deliveries(&r, 60).into_iter().enumerate() {
            let rate = r_lost(&r, j) / sent;
            let sd = (p * (1.0 - p) / sent).sqrt();
            assert!(
                (rate - p).abs() < 5.0 * sd + 60.0 / sent,
                "p = {p}, resource {j}: measured {rate}"
            );
        }
    }
}

fn r_lost(r: &RunResult, j: usize) -> f64 {
    r.bits_lost[j] as f64
}

#[test]
fn gilbert_elliott_loses_at_its_stationary_rate() {
    let s = Arc::new(Scenario::paper(2).unwrap());
    let (gb, bg, lg, lb) = (0.05, 0.2, 0.02, 0.6);
    let loss = Loss::GilbertElliott {
        good_to_bad: gb,
        bad_to_good: bg,
        loss_good: lg,
        loss_bad: lb,
    };
    let r = run(
        &s,
        Algorithm::Stochastic,
        20_000,
        Channel {
            loss,
            ..Channel::default()
        },
        None,
    );
    let bad = gb / (gb + bg);
    let want = (1.0 - bad) * lg + bad * lb; // 0.136
    for (j, sent) in deliveries(&r, 60).into_iter().enumerate() {
        let rate = r_lost(&r, j) / sent;
        // Bursts make losses correlated: judge against a generous multiple of the binomial sd.
        assert!(
            (rate - want).abs() < 0.02,
            "resource {j}: measured {rate}, stationary {want}"
        );
    }
}

#[test]
fn losing_everything_means_pure_additive_increase() {
    let s = Arc::new(Scenario::paper(1).unwrap());
    let r = run(
        &s,
        Algorithm::Deterministic,
        300,
        Channel {
            loss: Loss::Independent { p: 1.0 },
            ..Channel::default()
        },
        None,
    );
    for (j, res) in s.resources().iter().enumerate() {
        let mut x = 0.0;
        for _ in 0..300 {
            x += res.alpha;
        }
        assert!(r.demand[j * 60..(j + 1) * 60].iter().all(|&d| d == x), "resource {j}");
        assert!(r.events[j] > 0);
    }
}

#[test]
fn losing_nothing_changes_nothing() {
    let s = Arc::new(Scenario::paper(4).unwrap());
    for algorithm in [Algorithm::Deterministic, Algorithm::Stochastic, Algorithm::Classic] {
        let a = run(&s, algorithm, 2_000, Channel::default(), None);
        let b = run(
            &s,
            algorithm,
            2_000,
            Channel {
                loss: Loss::Independent { p: 0.0 },
                ..Channel::default()
            },
            None,
        );
        assert_eq!(a.demand, b.demand, "{algorithm}");
        assert_eq!(a.records, b.records, "{algorithm}");
        assert_eq!(b.bits_lost, vec![0, 0, 0]);
    }
}

#[test]
fn faults_are_bit_identical_on_one_and_two_threads() {
    let s = Arc::new(Scenario::paper_scaled(20_000, 5).unwrap());
    let channel = Channel {
        loss: Loss::GilbertElliott {
            good_to_bad: 0.1,
            bad_to_good: 0.3,
            loss_good: 0.05,
            loss_bad: 0.5,
        },
        extra_delay: ExtraDelay::Uniform { max: 3 },
    };
    for algorithm in [Algorithm::Deterministic, Algorithm::Stochastic] {
        let a = run(&s, algorithm, 150, channel.clone(), Some(1));
        let b = run(&s, algorithm, 150, channel.clone(), Some(2));
        assert_eq!(a.demand, b.demand, "{algorithm}");
        assert_eq!(a.records, b.records, "{algorithm}");
        assert_eq!(a.bits_lost, b.bits_lost, "{algorithm}");
        assert!(a.bits_lost.iter().all(|&l| l > 0));
    }
}

/// A control unit that signals an event on every resource at every step.
struct AlwaysEvents;

impl BitSource for AlwaysEvents {
    fn bits(&mut self, _: &Exchange<'_>, bits: &mut [bool]) -> aimd_core::Result<ControlFlow<()>> {
        bits.fill(true);
        Ok(ControlFlow::Continue(()))
    }
}

/// Classic AIMD under events on every resource at every step, through `loss`: per agent and
/// step, which resources the agent heard the event of (it decreased, or stayed at 0) and
/// which it missed (it increased by `alpha_j`).
fn heard(loss: Loss, steps: u64) -> Vec<Vec<bool>> {
    let s = Arc::new(Scenario::paper(3).unwrap());
    let (n, m) = (s.n_agents(), s.n_resources());
    let mut c = RunConfig::new(Algorithm::Classic, steps);
    c.channel = Channel {
        loss,
        ..Channel::default()
    };
    c.seed = 5;
    c.optimum = None;
    let mut e = Engine::new_remote(s, &c, 0..n, Box::new(AlwaysEvents)).unwrap();
    let mut out = Vec::new();
    for _ in 0..steps {
        let before = e.demand().to_vec();
        e.step().unwrap();
        for i in 0..n {
            out.push((0..m).map(|j| e.demand()[j * n + i] <= before[j * n + i]).collect());
        }
    }
    out
}

#[test]
fn a_per_step_loss_takes_all_of_an_agents_bits_of_a_step_together() {
    let p = 0.3;
    let steps = 400;
    // The first step's bits are those before the run (delay 1): none to hear or miss.
    let per_step = heard(Loss::PerStep { p }, steps);
    let cases = &per_step[60..];
    let lost = cases.iter().filter(|h| !h[0]).count() as f64;
    let whole = cases.iter().filter(|h| h.iter().all(|&b| b == h[0])).count();
    assert_eq!(
        whole,
        cases.len(),
        "an agent heard some resources' bits of a step and missed others"
    );
    let total = cases.len() as f64;
    let sd = (p * (1.0 - p) / total).sqrt();
    assert!(((lost / total) - p).abs() < 5.0 * sd, "lost {} of {total}", lost);
    // The check can fail: an independent loss of each bit mixes them.
    let independent = heard(Loss::Independent { p }, steps);
    let mixed = independent[60..]
        .iter()
        .filter(|h| h.iter().any(|&b| b != h[0]))
        .count();
    assert!(
        mixed > cases.len() / 4,
        "independent loss mixed only {mixed} agent-steps"
    );
}

#[test]
fn a_per_step_loss_is_bit_identical_on_one_and_two_threads() {
    let s = Arc::new(Scenario::paper_scaled(20_000, 5).unwrap());
    let channel = Channel {
        loss: Loss::PerStep { p: 0.2 },
        ..Channel::default()
    };
    for algorithm in [Algorithm::Deterministic, Algorithm::Stochastic] {
        let a = run(&s, algorithm, 150, channel.clone(), Some(1));
        let b = run(&s, algorithm, 150, channel.clone(), Some(2));
        assert_eq!(a.demand, b.demand, "{algorithm}");
        assert_eq!(a.records, b.records, "{algorithm}");
        assert_eq!(a.bits_lost, b.bits_lost, "{algorithm}");
        assert!(a.bits_lost.iter().all(|&l| l > 0));
    }
}

#[test]
fn bad_channels_are_named() {
    let s = Arc::new(Scenario::paper(1).unwrap());
    let mut c = RunConfig::new(Algorithm::Deterministic, 10);
    c.channel.loss = Loss::GilbertElliott {
        good_to_bad: 0.1,
        bad_to_good: -0.1,
        loss_good: 0.0,
        loss_bad: 1.0,
    };
    let e = simulate(&s, &c).unwrap_err().to_string();
    assert_eq!(
        e,
        "channel.loss.bad_to_good = -0.1 is out of range: expected a probability in [0, 1]"
    );
    c.channel = Channel {
        extra_delay: ExtraDelay::PerAgent { steps: vec![1; 59] },
        ..Channel::default()
    };
    assert!(
        simulate(&s, &c)
            .unwrap_err()
            .to_string()
            .contains("expected one per agent (n = 60)")
    );
}
