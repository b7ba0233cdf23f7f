//! The sliding-window average stays a mean of its samples: never NaN, never outside the
//! range of the demands in its window, close to the mean recomputed from scratch.
//! A running sum `sum += x - old` would lose its cancellation: the mean of non-negative
//! demands could go negative and `x^0.5` of it stop the run with NaN.

mod common;

use aimd_core::{
    Agents, Algorithm, Averaging, CostModel, Engine, Resource, RunConfig, Scenario, SeparablePolynomial, Term,
};
use proptest::prelude::*;
use std::sync::Arc;

/// One resource, `terms` = (coef, power) per agent, per-agent betas.
#[derive(Debug, Clone)]
struct Case {
    resource: Resource,
    terms: Vec<(f64, f64)>,
    beta: Vec<f64>,
    delay: usize,
    window: usize,
    steps: u64,
}

/// Runs `case` and checks, after every step and for every agent, that the average is finite,
/// lies in `[min, max]` of the agent's last `min(W, samples)` demands (`x(0) = 0` counts),
/// and is within rounding of their mean summed afresh.
fn check(case: &Case) {
    let n = case.terms.len();
    let terms: Vec<Term> = case
        .terms
        .iter()
        .enumerate()
        .map(|(i, &(coef, power))| Term {
            agent: i,
            resource: 0,
            coef,
            power,
        })
        .collect();
    let f = SeparablePolynomial::from_terms(n, 1, &terms).unwrap();
    let agents = Agents::new(CostModel::Separable(Arc::new(f)))
        .with_beta(case.beta.clone())
        .unwrap();
    let scenario = Arc::new(Scenario::new(vec![case.resource.clone()], agents).unwrap());
    let mut config = RunConfig::new(Algorithm::Deterministic, case.steps);
    config.delay = case.delay;
    config.optimum = None;
    config.averaging = Averaging::Window { steps: case.window };
    let mut engine = Engine::new(scenario, &config).unwrap();
    let mut history: Vec<Vec<f64>> = vec![vec![0.0; n]];
    for k in 1..=case.steps {
        engine.step().unwrap_or_else(|e| panic!("step {k}: {e}"));
        history.push(engine.demand().to_vec());
        let from = history.len().saturating_sub(case.window);
        for i in 0..n {
            let samples: Vec<f64> = history[from..].iter().map(|x| x[i]).collect();
            let lo = samples.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = samples.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let mean = engine.average()[i];
            assert!(
                mean.is_finite() && lo <= mean && mean <= hi,
                "step {k}, agent {i}: mean {mean:e} outside its samples' range [{lo:e}, {hi:e}]"
            );
            // Both take at most W + 1 roundings of values <= hi, each off by at most
            // eps * hi, or by the smallest subnormal once the values are that small.
            let fresh = samples.iter().sum::<f64>() / samples.len() as f64;
            let rounding = 4.0 * (case.window as f64 + 1.0) * (f64::EPSILON * hi + f64::from_bits(1));
            assert!(
                (mean - fresh).abs() <= rounding,
                "step {k}, agent {i}: mean {mean:e}, recomputed {fresh:e}"
            );
        }
    }
}

/// The run where a running-sum window stopped with "non-finite cost (NaN) at step 123,
/// agent 3" stays finite and in range.
#[test]
fn a_large_demand_leaving_the_window_keeps_the_mean_finite_and_in_range() {
    let powers = [4.0, 1.5, 4.0, 1.5, 1.5, 1.5, 1.5, 1.5, 1.5, 3.0];
    let mut beta = vec![0.0; 10];
    beta[..4].copy_from_slice(&[0.478, 0.0, 0.303, 0.324]);
    let case = Case {
        resource: Resource::new("r0", 0.5, 0.05122806986595172, 0.0, 1.5340604215776963)
            .unwrap()
            .with_threshold(0.5)
            .unwrap(),
        terms: powers.iter().map(|&p| (0.1, p)).collect(),
        beta,
        delay: 0,
        window: 19,
        steps: 168,
    };
    check(&case);
}

fn case_strategy() -> impl Strategy<Value = Case> {
    (1usize..12).prop_flat_map(|n| {
        (
            (0.2f64..20.0, 0.001f64..0.2, 0.0f64..0.9, 0.05f64..2.0, 0.3f64..=1.0),
            prop::collection::vec((0.05f64..10.0, 1.5f64..=4.0), n),
            prop::collection::vec(0.0f64..0.9, n),
            0usize..=2,
            2usize..=60,
            20u64..400,
        )
            .prop_map(|((c, a, b, g, th), terms, beta, delay, window, steps)| Case {
                resource: Resource::new("r0", c, a, b, g).unwrap().with_threshold(th).unwrap(),
                terms,
                beta,
                delay,
                window,
                steps,
            })
    })
}

proptest! {
    #![proptest_config(common::proptest_config(
        concat!(env!("CARGO_MANIFEST_DIR"), "/proptest-regressions/window_average.txt"),
        96,
    ))]

    /// Small one-resource scenarios with windowed averages: betas 0-0.9, powers 1.5-4,
    /// delays 0-2, windows 2-60.
    #[test]
    fn window_means_stay_in_their_samples_range(case in case_strategy()) {
        check(&case);
    }
}
