//! Solve times of the reference optimum on tourist populations of `n` agents with the
//! paper's resources scaled so that the capacity per agent matches the paper
//! (`C_j * n / 60`): the separable price search at n = 60, 10^4, 10^6 and clarabel at
//! n = 60, 10^4. Prints the median of several repetitions (the population is drawn once).
//!
//! `cargo run --release -p aimd-core --example optimum_timing [-- reps]`

use aimd_core::optimum::{self, kkt_report};
use aimd_core::{Agents, OptimumMethod, Resource, Scenario};
use std::time::Instant;

fn tourists(n: usize, seed: u64) -> Result<Scenario, aimd_core::AimdError> {
    let resources = Resource::paper()
        .into_iter()
        .map(|mut r| {
            r.capacity *= n as f64 / 60.0;
            r
        })
        .collect();
    Scenario::new(resources, Agents::tourist(n, seed)?)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let k = v.len();
    if k % 2 == 1 {
        v[k / 2]
    } else {
        0.5 * (v[k / 2 - 1] + v[k / 2])
    }
}

fn main() -> Result<(), aimd_core::AimdError> {
    let reps: usize = std::env::args()
        .nth(1)
        .map_or(5, |s| s.parse().expect("reps: an integer"));
    println!("threads: {}", rayon::current_num_threads());
    println!("method     n          median_s   min_s      max_s      outer_it  max_KKT   objective");
    let runs = [
        (OptimumMethod::Separable, 60),
        (OptimumMethod::Separable, 10_000),
        (OptimumMethod::Separable, 1_000_000),
        (OptimumMethod::Clarabel, 60),
        (OptimumMethod::Clarabel, 10_000),
    ];
    let mut fast_at_1e4 = None;
    for (method, n) in runs {
        let s = tourists(n, 1)?;
        let mut times = Vec::with_capacity(reps);
        let mut last = None;
        for _ in 0..reps {
            let t = Instant::now();
            let o = optimum::solve(&s, method)?;
            times.push(t.elapsed().as_secs_f64());
            last = Some(o);
        }
        let o = last.expect("reps >= 1");
        let kkt = kkt_report(&s, &o)?;
        let (lo, hi) = (
            times.iter().copied().fold(f64::INFINITY, f64::min),
            times.iter().copied().fold(0.0, f64::max),
        );
        println!(
            "{:<10} {n:<10} {:<10.3e} {lo:<10.3e} {hi:<10.3e} {:<9} {:<9.1e} {:.10e}{}",
            o.method.name(),
            median(times),
            o.iterations,
            kkt.max_violation(),
            o.objective,
            o.warning
                .as_deref()
                .map(|w| format!("  warning: {w}"))
                .unwrap_or_default()
        );
        if n == 10_000 {
            match method {
                OptimumMethod::Separable => fast_at_1e4 = Some(o),
                _ => {
                    if let Some(f) = &fast_at_1e4 {
                        let scale = f.x.iter().fold(0.0f64, |a, v| a.max(*v));
                        let dx = o.x.iter().zip(&f.x).fold(0.0f64, |a, (p, q)| a.max((p - q).abs())) / scale;
                        println!(
                            "n = 10^4: clarabel vs separable: max |dx| / max x* = {dx:.2e}, objective rel diff {:.2e}",
                            (o.objective / f.objective - 1.0).abs()
                        );
                    }
                }
            }
        }
    }
    Ok(())
}
