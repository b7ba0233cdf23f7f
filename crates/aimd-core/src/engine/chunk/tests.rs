use super::arch::*;
use crate::Algorithm;
use crate::Averaging;
use crate::engine::kernel::CHUNK;
use crate::{Channel, Engine, Loss, PopulationSchedule, RunConfig, Scenario};
use std::sync::Arc;

/// Demands, averages, events and lost bits after `steps` steps, as bits.
fn run(s: &Arc<Scenario>, c: &RunConfig, steps: u64) -> Vec<u64> {
    let mut e = Engine::new(s.clone(), c).unwrap();
    for _ in 0..steps {
        e.step().unwrap();
    }
    let floats = e.demand().iter().chain(e.average()).map(|v| v.to_bits());
    floats
        .chain(e.events().iter().copied())
        .chain(e.bits_lost().iter().copied())
        .collect()
}

/// The run-time typed copy ([`Baseline`], every chunk while the flag is set) gives the
/// bits of the specialised copies (on a CPU with AVX2, as CI's) for every algorithm and
/// every setting it stands in for: per-agent `alpha` and `beta`, agents leaving and
/// joining, forgetting and sliding-window averages, with and without a lossy channel
/// (which takes the run-time typed copy either way). 4200 agents: two full chunks and a
/// remainder; 60 agents: one chunk, whose specialised kernels run in blocks. Other tests
/// that run while the flag is set take the run-time typed copy too, which by this very
/// property changes none of their results.
#[test]
fn baseline_and_wide_copies_give_the_same_bits() {
    let mut runs = Vec::new();
    for n in [4_200, 60] {
        let s = Arc::new(Scenario::paper_scaled(n, 1).unwrap());
        let per_agent: Vec<f64> = (0..3 * n).map(|k| ((k * 37) % 101) as f64 / 101.0).collect();
        let agents = s.agents().clone();
        let agents = agents
            .with_alpha(per_agent.iter().map(|v| 0.01 + 0.02 * v).collect())
            .unwrap();
        let agents = agents
            .with_beta(per_agent.iter().map(|v| 0.2 + 0.6 * v).collect())
            .unwrap();
        let per = Arc::new(Scenario::new(s.resources().to_vec(), agents).unwrap());
        for algorithm in [Algorithm::Deterministic, Algorithm::Stochastic, Algorithm::Classic] {
            let mut c = RunConfig::new(algorithm, 150);
            c.seed = 11;
            c.optimum = None;
            runs.push((s.clone(), c.clone()));
            runs.push((per.clone(), c.clone()));
            let mut churn = c.clone();
            churn.population = PopulationSchedule::default()
                .leave_at(100, (0..n).step_by(7))
                .join_at(60, (0..n).skip(3).step_by(11));
            churn.averaging = Averaging::Exponential { weight: 0.01 };
            runs.push((s.clone(), churn.clone()));
            let mut window = c.clone();
            window.averaging = Averaging::Window { steps: 40 };
            runs.push((per.clone(), window));
            churn.channel = Channel {
                loss: Loss::Independent { p: 0.3 },
                ..Channel::default()
            };
            runs.push((s.clone(), churn));
        }
    }
    let wide: Vec<_> = runs.iter().map(|(s, c)| run(s, c, 150)).collect();
    BASELINE_ONLY.store(true, std::sync::atomic::Ordering::Relaxed);
    let baseline: Vec<_> = runs.iter().map(|(s, c)| run(s, c, 150)).collect();
    BASELINE_ONLY.store(false, std::sync::atomic::Ordering::Relaxed);
    for (((s, c), w), b) in runs.iter().zip(&wide).zip(&baseline) {
        assert!(
            w == b,
            "{} agents, {} ({:?}, {:?}, {} population changes, per-agent parameters: {}): the two copies differ",
            s.n_agents(),
            c.algorithm,
            c.channel,
            c.averaging,
            c.population.changes.len(),
            s.agents().beta().is_some()
        );
    }
    // The runs moved: some agents backed off and S-AIMD's draws were used.
    assert!(wide[5] != wide[0] && wide[0] != wide[1] && wide[0] != wide[2]);
}

/// S-AIMD's draws computed inside the AVX-512 decrease loop (full chunks of a fixed
/// population on a perfect channel with a common `beta`, on a CPU with AVX-512 DQ/VL) give
/// the bits of the draws filled first and the decrease in the run-time typed copy:
/// one-chunk steps below and at the threshold, and a full chunk plus one, with a
/// common and a per-agent `beta` (which fills its draws) and with agents leaving on a
/// lossy channel. Elsewhere both runs take the filled path.
#[test]
fn fused_draws_give_the_filled_bits() {
    let mut checked = 0;
    for n in [FUSED_DRAWS_MIN - 1, FUSED_DRAWS_MIN, 1_000, CHUNK + 1] {
        let s = Arc::new(Scenario::paper_scaled(n, 3).unwrap());
        let beta: Vec<f64> = (0..3 * n)
            .map(|k| 0.2 + 0.6 * ((k * 37) % 101) as f64 / 101.0)
            .collect();
        let per_beta =
            Arc::new(Scenario::new(s.resources().to_vec(), s.agents().clone().with_beta(beta).unwrap()).unwrap());
        let mut c = RunConfig::new(Algorithm::Stochastic, 200);
        c.seed = 5;
        c.optimum = None;
        let mut lossy = c.clone();
        lossy.channel = Channel {
            loss: Loss::Independent { p: 0.2 },
            ..Channel::default()
        };
        lossy.population = PopulationSchedule::default().leave_at(80, (0..n).step_by(5));
        for (s, c) in [(&s, &c), (&per_beta, &c), (&s, &lossy)] {
            let wide = run(s, c, 200);
            BASELINE_ONLY.store(true, std::sync::atomic::Ordering::Relaxed);
            let baseline = run(s, c, 200);
            BASELINE_ONLY.store(false, std::sync::atomic::Ordering::Relaxed);
            assert!(
                wide == baseline,
                "{n} agents ({:?}): the fused and filled draws differ",
                c.channel
            );
            let events = &wide[2 * 3 * n..][..3];
            assert!(events.iter().any(|&e| e > 0), "{n} agents: no event in 200 steps");
            checked += 1;
        }
    }
    assert_eq!(checked, 12);
}

/// Scaling factors that are all finite but whose sum over a chunk overflows (ratios of
/// 2e305) are no error: every agent's `lambda` clamps to 1 and it backs off to
/// `beta x`: the chunk moves, it is not skipped with its state unmoved and its sum 0.
#[test]
fn finite_factors_whose_sum_overflows_still_back_off() {
    use crate::{Agents, Resource, SeparablePolynomial, Term};
    let n = 3_000;
    let terms: Vec<Term> = (0..n)
        .map(|agent| Term {
            agent,
            resource: 0,
            coef: 1e305,
            power: 2.0,
        })
        .collect();
    let agents = Agents::separable(SeparablePolynomial::from_terms(n, 1, &terms).unwrap());
    let r = Resource::new("r", 1.0, 0.01, 0.5, 0.01).unwrap();
    let s = Arc::new(Scenario::new(vec![r], agents).unwrap());
    let mut c = RunConfig::new(Algorithm::Deterministic, 100);
    c.optimum = None;
    let mut e = Engine::new(s, &c).unwrap();
    let mut backed_off = 0;
    for _ in 0..100 {
        let before = e.demand().to_vec();
        e.step().unwrap();
        if e.last_bits()[0] {
            backed_off += 1;
            for (i, (&now, &was)) in e.demand().iter().zip(&before).enumerate() {
                assert_eq!(now, 0.5 * was, "agent {i} at step {}", e.current_step());
            }
            let sum: f64 = e.demand().iter().sum();
            assert!(
                (e.total_demand()[0] - sum).abs() <= 1e-12 * sum,
                "total {}",
                e.total_demand()[0]
            );
        }
    }
    assert!(backed_off > 0, "no event in 100 steps");
    assert_eq!(e.lambda_clamped()[0], backed_off * n as u64);
}

/// The same for tourist costs held as 4-byte codes (more than 32,768 agents: the fused
/// ratio looks its rows up per agent instead of reading decoded columns).
#[test]
fn both_copies_agree_on_coded_costs() {
    let s = Arc::new(Scenario::paper_scaled(40_000, 1).unwrap());
    for algorithm in [Algorithm::Deterministic, Algorithm::Stochastic] {
        let mut c = RunConfig::new(algorithm, 60);
        c.optimum = None;
        let wide = run(&s, &c, 60);
        BASELINE_ONLY.store(true, std::sync::atomic::Ordering::Relaxed);
        let baseline = run(&s, &c, 60);
        BASELINE_ONLY.store(false, std::sync::atomic::Ordering::Relaxed);
        assert!(wide == baseline, "{algorithm}: the two copies differ");
        let events = &wide[2 * 3 * 40_000..][..3];
        assert!(events.iter().any(|&e| e > 0), "{algorithm}: no event in 60 steps");
    }
}
