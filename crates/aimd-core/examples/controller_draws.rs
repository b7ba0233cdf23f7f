//! Exploration: the integral controller against fixed thresholds over many tourist draws.
//!
//! `cargo run --release -p aimd-core --example controller_draws -- ALG MAXTH SEED_FROM SEED_TO`

use aimd_core::{Algorithm, ControlPolicy, RunConfig, Scenario, simulate};
use std::sync::Arc;

fn main() -> aimd_core::Result<()> {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let alg = Algorithm::parse(&a[0])?;
    let maxth: f64 = a[1].parse().unwrap();
    let (from, to): (u64, u64) = (a[2].parse().unwrap(), a[3].parse().unwrap());
    println!("seed,policy,step,ex0,ex1,ex2,dist,ratio,g0,g1,g2");
    for seed in from..=to {
        let s = Arc::new(Scenario::paper(seed)?);
        for (name, pol) in [
            ("fixed", ControlPolicy::Fixed),
            (
                "integral",
                ControlPolicy::Integral {
                    gain: 0.01,
                    min_threshold: 0.5,
                    max_threshold: maxth,
                },
            ),
        ] {
            let mut c = RunConfig::new(alg, 30_000);
            c.seed = seed;
            c.control = pol;
            c.record_every = 10_000;
            let r = simulate(&s, &c)?;
            for rec in &r.records {
                if rec.step < 20_000 {
                    continue;
                }
                let ex: Vec<f64> = rec
                    .sum_average
                    .iter()
                    .zip(s.resources())
                    .map(|(x, res)| 100.0 * (x / res.capacity - 1.0))
                    .collect();
                let d = rec.distance.as_ref().unwrap();
                let dist = d.mean_rel.iter().sum::<f64>() / 3.0;
                println!(
                    "{seed},{name},{},{:.4},{:.4},{:.4},{:.5},{:.5},{:.4},{:.4},{:.4}",
                    rec.step,
                    ex[0],
                    ex[1],
                    ex[2],
                    dist,
                    d.cost_ratio,
                    rec.threshold[0],
                    rec.threshold[1],
                    rec.threshold[2]
                );
            }
        }
    }
    Ok(())
}
