//! A sweep's wall time: the paper's scenario (60 tourist agents, seed 1), S-AIMD,
//! 1,000 runs of 10,000 steps with seeds 0..1000, one record per run (at the last step),
//! the optimum solved once and shared. Prints the wall time of the whole sweep, the cost
//! per run, and the same sweep on one thread for the speed-up.
//!
//! `cargo run --release -p aimd-core --example sweep_timing [-- runs steps [algorithm]]`

use aimd_core::{Algorithm, RunConfig, Scenario, Sweep};
use std::sync::Arc;
use std::time::Instant;

fn main() -> Result<(), aimd_core::AimdError> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let int = |k: usize, default: u64| {
        args.get(k)
            .map_or(default, |a| a.parse().expect("runs and steps are integers"))
    };
    let (runs, steps) = (int(0, 1000), int(1, 10_000));
    let algorithm = Algorithm::parse(args.get(2).map_or("stochastic", String::as_str))?;
    let scenario = Arc::new(Scenario::paper(1)?);
    let mut base = RunConfig::new(algorithm, steps);
    base.record_every = steps;
    let sweep = Sweep::grid(scenario, base, Vec::new(), Some((0..runs).collect()))?;
    let threads = rayon::current_num_threads();
    let t = Instant::now();
    let all = sweep.run(&())?;
    let wall = t.elapsed().as_secs_f64();
    println!(
        "{algorithm}: {runs} runs x {steps} steps, {threads} threads: {wall:.3} s ({:.3} ms per run, {} rows)",
        1e3 * wall / runs as f64,
        all.table().run.len()
    );
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("a thread");
    let t = Instant::now();
    let single = one.install(|| sweep.run(&()))?;
    let wall1 = t.elapsed().as_secs_f64();
    println!(
        "same sweep on 1 thread: {wall1:.3} s ({:.3} ms per run); speed-up {:.2}; identical records: {}",
        1e3 * wall1 / runs as f64,
        wall1 / wall,
        all.runs.iter().zip(&single.runs).all(|(a, b)| a.records == b.records)
    );
    Ok(())
}
