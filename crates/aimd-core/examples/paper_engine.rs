//! The engine side of the paper's experiment (docs/model.md section 5): derivative spreads, sums
//! of averages against capacity and event counts for D-AIMD and S-AIMD on a few seeds.
//!
//! `cargo run --release -p aimd-core --example paper_engine [-- seeds...]`

use aimd_core::{Algorithm, RunConfig, Scenario, simulate};
use std::sync::Arc;

fn main() -> aimd_core::Result<()> {
    let seeds: Vec<u64> = std::env::args().skip(1).map(|s| s.parse().expect("seed")).collect();
    let seeds = if seeds.is_empty() { vec![1, 2, 3] } else { seeds };
    let checkpoints = [500u64, 1_000, 3_000, 5_000, 10_000, 30_000];
    println!("seed,algorithm,step,resource,grad_spread,sum_average,capacity,events,lambda_clamped,seconds");
    for &seed in &seeds {
        let scenario = Arc::new(Scenario::paper(seed)?);
        for algorithm in [Algorithm::Deterministic, Algorithm::Stochastic] {
            for &steps in &checkpoints {
                let mut config = RunConfig::new(algorithm, steps);
                config.seed = seed;
                config.record_every = steps;
                config.optimum = None;
                let r = simulate(&scenario, &config)?;
                let rec = r.last_record().expect("last step is recorded");
                for (j, res) in scenario.resources().iter().enumerate() {
                    println!(
                        "{seed},{},{steps},{},{:.4},{:.4},{},{},{},{:.6}",
                        algorithm,
                        res.name,
                        rec.gradient[j].spread,
                        rec.sum_average[j],
                        res.capacity,
                        rec.events[j],
                        rec.lambda_clamped[j],
                        r.wall_seconds
                    );
                }
            }
        }
    }
    Ok(())
}
