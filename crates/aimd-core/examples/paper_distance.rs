//! D-AIMD and S-AIMD against the reference optimum on the paper's scenario (n = 60,
//! docs/model.md section 5): mean relative distance `sum_i |xbar_ij - x*_ij| / sum_i x*_ij` per
//! resource and the social-cost ratio `sum_i f_i(xbar_i) / sum_i f_i(x*_i)` at 1,000, 5,000,
//! 10,000 and 30,000 steps, for seeds 1, 2, 3 (cost-draw seed; S-AIMD's draws use seed 0).
//!
//! `cargo run --release -p aimd-core --example paper_distance [-- seeds...]`

use aimd_core::optimum::{self, kkt_report};
use aimd_core::{Algorithm, OptimumMethod, Resource, RunConfig, Scenario, Simulation};
use std::sync::Arc;

const STEPS: [u64; 4] = [1_000, 5_000, 10_000, 30_000];

fn main() -> Result<(), aimd_core::AimdError> {
    let seeds: Vec<u64> = std::env::args()
        .skip(1)
        .map(|s| s.parse().expect("seeds are integers"))
        .collect();
    let seeds = if seeds.is_empty() { vec![1, 2, 3] } else { seeds };
    println!("seed algorithm     steps  rel_RAM    rel_CPU    rel_disk   cost_ratio  sum_avg/C (RAM, CPU, disk)");
    for seed in seeds {
        let scenario = Arc::new(Scenario::paper(seed)?);
        let opt = Arc::new(optimum::solve(&scenario, OptimumMethod::Auto)?);
        let kkt = kkt_report(&scenario, &opt)?;
        eprintln!(
            "seed {seed}: x* by {} in {:.2e} s, prices {:.6?}, objective {:.6}, max KKT residual {:.1e}",
            opt.method.name(),
            opt.seconds,
            opt.prices,
            opt.objective,
            kkt.max_violation()
        );
        for algorithm in [Algorithm::Deterministic, Algorithm::Stochastic] {
            let mut config = RunConfig::new(algorithm, *STEPS.last().unwrap());
            config.record_every = 1_000; // every step of STEPS is a multiple
            let result = Simulation::new(scenario.clone(), config)?
                .with_optimum(opt.clone())
                .run(&mut ())?;
            // How much of the distance is the averages' overshoot of the capacities: the
            // optimum for capacities equal to the final sums of the averages, against them.
            let final_sums = result.last_record().expect("records").sum_average.clone();
            let resources = scenario
                .resources()
                .iter()
                .zip(&final_sums)
                .map(|(r, &c)| Resource {
                    capacity: c,
                    ..r.clone()
                })
                .collect();
            let scaled = Scenario::new(resources, scenario.agents().clone())?;
            let opt_scaled = optimum::solve(&scaled, OptimumMethod::Auto)?;
            let n = scenario.n_agents();
            let shape: Vec<f64> = (0..3)
                .map(|j| {
                    let (a, b) = (&result.average[j * n..(j + 1) * n], &opt_scaled.x[j * n..(j + 1) * n]);
                    a.iter().zip(b).map(|(p, q)| (p - q).abs()).sum::<f64>() / final_sums[j]
                })
                .collect();
            eprintln!(
                "seed {seed} {}: at {} steps, distance to the optimum for capacities = sum of averages: {:.3e} {:.3e} {:.3e}",
                algorithm.name(),
                result.steps,
                shape[0],
                shape[1],
                shape[2]
            );
            for &k in &STEPS {
                let r = result.records.iter().find(|r| r.step == k).expect("step recorded");
                let d = r.distance.as_ref().expect("optimum given");
                let caps = scenario.capacities();
                println!(
                    "{seed:<4} {:<13} {k:>6}  {:<9.3e}  {:<9.3e}  {:<9.3e}  {:.6}    {:.5} {:.5} {:.5}",
                    algorithm.name(),
                    d.mean_rel[0],
                    d.mean_rel[1],
                    d.mean_rel[2],
                    d.cost_ratio,
                    r.sum_average[0] / caps[0],
                    r.sum_average[1] / caps[1],
                    r.sum_average[2] / caps[2],
                );
            }
        }
    }
    Ok(())
}
