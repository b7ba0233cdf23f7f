//! Temporal blocking (`Engine::step_block`): with feedback delay `d >= 2` a pass over the
//! state advances up to `d` steps, and every number must be the bits of the engine stepped
//! one step at a time (`Engine::step`): demands, averages, totals, events, clamped counts,
//! bits, thresholds, records and errors, at steps inside blocks and at their boundaries.

use aimd_core::{
    Agents, AimdError, Algorithm, Averaging, Channel, ControlPolicy, Engine, Loss, MAX_BLOCK_STEPS, Observer,
    PopulationSchedule, Resource, RunConfig, Scenario, SeparablePolynomial, Simulation, Term, record, shard_ranges,
    simulate,
};
use std::ops::ControlFlow;
use std::sync::Arc;

mod common;

/// Everything an engine shows, as bits (f64 by their bit patterns).
fn snapshot(e: &Engine) -> Vec<u64> {
    let mut v: Vec<u64> = e.demand().iter().chain(e.average()).map(|x| x.to_bits()).collect();
    v.extend(e.total_demand().iter().map(|x| x.to_bits()));
    v.extend(e.thresholds().iter().map(|x| x.to_bits()));
    v.extend(e.events());
    v.extend(e.lambda_clamped());
    v.extend(e.bits_lost());
    v.extend(e.last_bits().iter().map(|&b| u64::from(b)));
    v.push(e.current_step());
    v
}

/// A fixed sequence of block requests from 1 to 9 steps: blocks end inside and at the
/// boundaries of `d`-step blocks, and some requests are longer than a block may be.
fn spans(seed: u64) -> impl Iterator<Item = u64> {
    let mut s = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
    std::iter::from_fn(move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        Some(1 + s % 9)
    })
}

fn config(algorithm: Algorithm, delay: usize, threads: usize, steps: u64) -> RunConfig {
    let mut c = RunConfig::new(algorithm, steps);
    c.delay = delay;
    c.threads = Some(threads);
    c.seed = 7;
    c.optimum = None;
    c
}

/// Runs `steps` steps one at a time and in blocks of the requested spans, and compares the
/// two engines after every block request. Returns the events of the stepped run.
fn blocked_is_stepped(s: &Arc<Scenario>, c: &RunConfig, steps: u64) -> Vec<u64> {
    let what = format!(
        "{} agents, {}, d = {}, {:?} threads",
        s.n_agents(),
        c.algorithm,
        c.delay,
        c.threads
    );
    let mut one = Engine::new(s.clone(), c).unwrap();
    let mut blocked = Engine::new(s.clone(), c).unwrap();
    assert_eq!(
        blocked.block_steps(),
        c.delay.min(MAX_BLOCK_STEPS) as u64,
        "{what}: blocking applies"
    );
    let mut checked = 0;
    for span in spans(c.delay as u64 * 31 + s.n_agents() as u64) {
        let k = blocked.current_step();
        if k >= steps {
            break;
        }
        let span = span.min(steps - k);
        let done = blocked.step_block(span).unwrap();
        assert_eq!(done, span.min(blocked.block_steps()), "{what}: step {k}");
        for _ in 0..done {
            one.step().unwrap();
        }
        assert!(
            snapshot(&one) == snapshot(&blocked),
            "{what}: differs at step {}",
            k + done
        );
        checked += 1;
    }
    assert!(checked > steps / 9, "{what}: {checked} comparisons");
    one.events().to_vec()
}

#[test]
fn blocks_give_the_bits_of_single_steps() {
    // 60 agents: one chunk; 5000: two full chunks and a remainder; both run on the calling
    // thread whatever the threads (below 16 chunks); 40000: 20 chunks, split over 1 or 2
    // threads (both for every delay, across the algorithms).
    for (n, steps) in [(60usize, 120u64), (5_000, 70)] {
        let s = Arc::new(Scenario::paper_scaled(n, 3).unwrap());
        for algorithm in [Algorithm::Deterministic, Algorithm::Stochastic, Algorithm::Classic] {
            for d in [2, 3, 4, 7] {
                let events = blocked_is_stepped(&s, &config(algorithm, d, 1 + d % 2, steps), steps);
                assert!(
                    events.iter().all(|&e| e > 0),
                    "{n} agents, {algorithm}, d = {d}: no event"
                );
            }
        }
    }
    let s = Arc::new(Scenario::paper_scaled(40_000, 3).unwrap());
    let (d_aimd, s_aimd, classic) = (Algorithm::Deterministic, Algorithm::Stochastic, Algorithm::Classic);
    for (d, algorithm, threads) in [
        (2, d_aimd, 1),
        (3, s_aimd, 2),
        (4, classic, 1),
        (7, d_aimd, 2),
        (4, s_aimd, 2),
        (2, classic, 2),
    ] {
        let events = blocked_is_stepped(&s, &config(algorithm, d, threads, 32), 32);
        assert!(
            events.iter().any(|&e| e > 0),
            "40000 agents, {algorithm}, d = {d}: no event"
        );
    }
}

/// Per-agent parameters, a forgetting average and the integral controller block too.
#[test]
fn blocks_with_per_agent_parameters_forgetting_and_integral_control() {
    let base = Scenario::paper_scaled(5_000, 5).unwrap();
    let n = base.n_agents();
    let alpha: Vec<f64> = (0..3 * n).map(|i| 0.01 + (i % 17) as f64 * 1e-3).collect();
    let beta: Vec<f64> = (0..3 * n).map(|i| 0.5 + (i % 5) as f64 * 0.05).collect();
    let agents = base
        .agents()
        .clone()
        .with_alpha(alpha)
        .unwrap()
        .with_beta(beta)
        .unwrap();
    let s = Arc::new(Scenario::new(base.resources().to_vec(), agents).unwrap());
    for algorithm in [Algorithm::Deterministic, Algorithm::Stochastic] {
        let mut c = config(algorithm, 3, 2, 80);
        c.averaging = Averaging::Exponential { weight: 0.02 };
        blocked_is_stepped(&s, &c, 80);
        c.averaging = Averaging::Full;
        c.control = ControlPolicy::integral(0.05);
        blocked_is_stepped(&s, &c, 80);
    }
}

/// Stops any run at a fixed step, and declares it: blocks end on multiples of `every`.
struct StopAt {
    at: u64,
    every: u64,
    seen: Vec<u64>,
}

impl Observer for StopAt {
    fn on_step(&mut self, step: u64, _steps: u64) -> ControlFlow<()> {
        self.seen.push(step);
        if step == self.at {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    }
    fn decides_every(&self) -> u64 {
        self.every
    }
}

/// `simulate` in blocks: the records (every 5 steps with d = 4, so blocks end inside and at
/// their natural boundaries) and the final state are those of a run stepped one at a time,
/// also when an observer stops it.
#[test]
fn simulated_records_and_stops_are_those_of_single_steps() {
    let s = Arc::new(Scenario::paper_scaled(5_000, 2).unwrap());
    for algorithm in [Algorithm::Deterministic, Algorithm::Stochastic, Algorithm::Classic] {
        for (d, every, stop_every) in [(4usize, 5u64, u64::MAX), (3, 7, 10), (7, 10, 1)] {
            let steps = 93;
            let mut c = config(algorithm, d, 2, steps);
            c.record_every = every;
            let stop_at = if stop_every == u64::MAX { u64::MAX } else { 60 };
            let mut obs = StopAt {
                at: stop_at,
                every: stop_every,
                seen: Vec::new(),
            };
            let r = Simulation::new(s.clone(), c.clone()).unwrap().run(&mut obs).unwrap();
            // The same run by hand, one step at a time.
            let mut e = Engine::new(s.clone(), &c).unwrap();
            assert!(e.block_steps() > 1);
            let mut records = Vec::new();
            while e.current_step() < steps {
                e.step().unwrap();
                let k = e.current_step();
                if k.is_multiple_of(every) || k == steps || k == stop_at {
                    records.push(record(&e, None, None).unwrap());
                }
                if k == stop_at {
                    break;
                }
            }
            let what = format!("{algorithm}, d = {d}, every {every}, stop {stop_at}");
            assert_eq!(r.steps, e.current_step(), "{what}");
            assert_eq!(r.complete, stop_at == u64::MAX, "{what}");
            assert_eq!(format!("{:?}", r.records), format!("{records:?}"), "{what}");
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert!(
                bits(&r.demand) == bits(e.demand()) && bits(&r.average) == bits(e.average()),
                "{what}"
            );
            assert_eq!(r.events, e.events(), "{what}");
            let want: Vec<u64> = (1..r.steps.min(steps - 1) + 1).collect();
            assert_eq!(obs.seen, want, "{what}: the observer sees every step once");
        }
    }
}

/// A gradient that overflows at the first decrease of two agents in different chunks and
/// resources: the blocked engine reports the error of the stepped one, at the same step, and
/// stops there (its step, events and totals are those of that step).
#[test]
fn a_failed_step_in_a_block_is_reported_as_stepped() {
    let (n, m) = (5_000, 2);
    let mut terms = Vec::new();
    for i in 0..n {
        for j in 0..m {
            let huge = (i, j) == (4_500, 1) || (i, j) == (2_100, 0);
            terms.push(Term {
                agent: i,
                resource: j,
                coef: if huge { 1e308 } else { 1.0 },
                power: 2.0,
            });
        }
    }
    let agents = Agents::separable(SeparablePolynomial::from_terms(n, m, &terms).unwrap());
    let resources = vec![
        Resource::new("a", 800.0, 0.3, 0.5, 0.01).unwrap(),
        Resource::new("b", 500.0, 0.2, 0.5, 0.01).unwrap(),
    ];
    let s = Arc::new(Scenario::new(resources, agents).unwrap());
    for d in [2, 3, 4, 7] {
        for threads in [1, 2] {
            let mut c = config(Algorithm::Deterministic, d, threads, 200);
            c.record_every = 200; // a record's gradients would overflow first: let the step find it
            let mut one = Engine::new(s.clone(), &c).unwrap();
            let err_one = loop {
                if let Err(e) = one.step() {
                    break e;
                }
            };
            let mut blocked = Engine::new(s.clone(), &c).unwrap();
            let err_blocked = loop {
                if let Err(e) = blocked.step_block(u64::MAX) {
                    break e;
                }
            };
            assert!(matches!(err_one, AimdError::NonFinite { .. }), "{err_one:?}");
            assert_eq!(format!("{err_one:?}"), format!("{err_blocked:?}"), "d = {d}");
            assert_eq!(one.current_step(), blocked.current_step(), "d = {d}");
            assert_eq!(one.events(), blocked.events(), "d = {d}");
            let totals = |e: &Engine| e.total_demand().iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(totals(&one), totals(&blocked), "d = {d}");
            assert!(
                blocked.step_block(4).is_err() && blocked.step().is_err(),
                "the engine stays stopped"
            );
            let via_simulate = simulate(&s, &c).unwrap_err();
            assert_eq!(format!("{via_simulate:?}"), format!("{err_one:?}"), "d = {d}");
        }
    }
}

/// Where blocking does not apply the engine advances one step at a time, as `step`.
#[test]
fn runs_that_cannot_block_step_one_at_a_time() {
    let s = Arc::new(Scenario::paper_scaled(300, 1).unwrap());
    let base = config(Algorithm::Deterministic, 4, 1, 30);
    let mut cases = Vec::new();
    let mut c = base.clone();
    c.delay = 1;
    cases.push(("delay 1", c));
    let mut c = base.clone();
    c.delay = 0;
    cases.push(("delay 0", c));
    let mut c = base.clone();
    c.channel = Channel {
        loss: Loss::Independent { p: 0.2 },
        ..Channel::default()
    };
    cases.push(("lossy channel", c));
    let mut c = base.clone();
    c.population = PopulationSchedule::default().leave_at(10, [3, 4]);
    cases.push(("churn", c));
    let mut c = base.clone();
    c.averaging = Averaging::Window { steps: 5 };
    cases.push(("window", c));
    for (what, c) in cases {
        let mut a = Engine::new(s.clone(), &c).unwrap();
        let mut b = Engine::new(s.clone(), &c).unwrap();
        assert_eq!(b.block_steps(), 1, "{what}");
        for _ in 0..30 {
            assert_eq!(b.step_block(5).unwrap(), 1, "{what}");
            a.step().unwrap();
            assert!(snapshot(&a) == snapshot(&b), "{what}");
        }
    }
}

/// Shards advance in the same blocks (their lengths depend on the configuration only): a
/// run split into 3 shards gives the records and arrays of the whole run, and a shard that
/// fails inside a block stops every shard at the step where they stop step by step.
#[test]
fn shards_block_together() {
    let s = Arc::new(Scenario::paper_scaled(9_000, 4).unwrap());
    let n = s.n_agents();
    for (algorithm, d) in [(Algorithm::Deterministic, 4), (Algorithm::Stochastic, 3)] {
        let mut c = config(algorithm, d, 1, 47);
        c.record_every = 5;
        let whole = simulate(&s, &c).unwrap();
        let parts: Vec<_> = common::in_shards(n, 3, |_, shard| {
            Simulation::new_shard(s.clone(), c.clone(), shard)
                .unwrap()
                .run(&mut ())
                .unwrap()
        });
        let what = format!("{algorithm}, d = {d}");
        let mut demand = vec![0u64; 3 * n];
        for (p, r) in parts.iter().zip(shard_ranges(n, 3)) {
            assert_eq!(format!("{:?}", p.records), format!("{:?}", whole.records), "{what}");
            for j in 0..3 {
                for (i, v) in r.clone().zip(&p.demand[j * r.len()..(j + 1) * r.len()]) {
                    demand[j * n + i] = v.to_bits();
                }
            }
        }
        let want: Vec<u64> = whole.demand.iter().map(|v| v.to_bits()).collect();
        assert!(demand == want, "{what}: the shards' demands are the whole run's");
    }

    // The last agent grows past f64::MAX at step 2 (x(1) = 1e308): in the first block.
    let n = 3 * aimd_core::CHUNK_AGENTS;
    let s0 = Scenario::paper_scaled(n, 1).unwrap();
    let mut alpha: Vec<f64> = (0..n).flat_map(|_| s0.resources().iter().map(|r| r.alpha)).collect();
    alpha[(n - 1) * 3] = 1e308;
    let agents = s0.agents().clone().with_alpha(alpha).unwrap();
    let s = Arc::new(Scenario::new(s0.resources().to_vec(), agents).unwrap());
    let c = config(Algorithm::Deterministic, 4, 1, 10);
    let errors = |blocked: bool| -> Vec<(String, u64)> {
        common::in_shards(n, 3, |_, shard| {
            let mut e = Engine::new_shard(s.clone(), &c, shard).unwrap();
            let err = (0..10)
                .find_map(|_| if blocked { e.step_block(4).err() } else { e.step().err() })
                .map(|e| e.to_string())
                .unwrap_or_default();
            (err, e.current_step())
        })
    };
    let (stepped, blocked) = (errors(false), errors(true));
    assert!(
        stepped[2].0.contains("non-finite demand (inf) at step 2"),
        "{stepped:?}"
    );
    assert!(stepped[0].0.contains("another shard failed"), "{stepped:?}");
    assert_eq!(stepped, blocked);
}
