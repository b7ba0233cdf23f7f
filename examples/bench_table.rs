//! Engine side of the performance table (`benches/compare.sh` runs this and the numpy
//! baseline): nanoseconds per agent-resource-step of D-AIMD and S-AIMD at a steady state,
//! the bytes each step must move (from the layout and the events that occurred), the
//! measured triad bandwidth, and the 1 -> 2 thread speed-up at 10^6 agents.
//!
//! `cargo run --release --example bench_table [-- n1 n2 ...]` prints CSV on stdout.

use aimd::{Algorithm, Engine, RunConfig, Scenario};
use std::sync::Arc;
use std::time::Instant;

const REPS: usize = 7;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn engine(n: usize, algorithm: Algorithm, threads: Option<usize>) -> Engine {
    let scenario = Arc::new(Scenario::paper_scaled(n, 1).expect("valid"));
    let mut c = RunConfig::new(algorithm, 1);
    c.threads = threads;
    c.seed = 7;
    c.optimum = None;
    let mut e = Engine::new(scenario, &c).expect("valid");
    for _ in 0..200 {
        e.step().expect("finite");
    }
    e
}

/// Bytes a step must move per agent and resource: read and write `x` and `xbar` (32 bytes);
/// on a decrease also read the resource's coefficient slots (8 bytes each).
fn bytes_per_step(e: &Engine, events_during: &[u64], steps: u64) -> f64 {
    let s = e.scenario();
    let f = s.agents().cost().as_separable().expect("tourist costs are separable");
    let n = s.n_agents() as f64;
    (0..s.n_resources())
        .map(|j| {
            let dec = events_during[j] as f64 / steps as f64;
            n * (32.0 + dec * f.gradient_bytes_per_agent(j) as f64)
        })
        .sum()
}

/// Median seconds per step over `REPS` repetitions of `k` steps, and bytes per step.
fn time_steps(e: &mut Engine) -> (f64, f64) {
    let n = e.scenario().n_agents();
    let k = ((3e7 / (3.0 * n as f64)) as u64).clamp(5, 20_000);
    let before = e.events().to_vec();
    let mut secs = Vec::new();
    for _ in 0..REPS {
        let t = Instant::now();
        for _ in 0..k {
            e.step().expect("finite");
        }
        secs.push(t.elapsed().as_secs_f64() / k as f64);
    }
    let during: Vec<u64> = e.events().iter().zip(&before).map(|(a, b)| a - b).collect();
    (median(secs), bytes_per_step(e, &during, k * REPS as u64))
}

fn triad_bandwidth() -> f64 {
    const LEN: usize = 1 << 23;
    let (mut a, b, c) = (vec![0.0f64; LEN], vec![1.0f64; LEN], vec![2.0f64; LEN]);
    let mut secs = Vec::new();
    for r in 0..REPS {
        let s = 0.5 + r as f64;
        let t = Instant::now();
        for ((a, b), c) in a.iter_mut().zip(&b).zip(&c) {
            *a = b + s * c;
        }
        secs.push(t.elapsed().as_secs_f64());
        std::hint::black_box(&a);
    }
    24.0 * LEN as f64 / median(secs)
}

fn main() {
    let sizes: Vec<usize> = std::env::args().skip(1).map(|s| s.parse().expect("n")).collect();
    let sizes = if sizes.is_empty() {
        vec![60, 1_000, 10_000, 100_000, 1_000_000]
    } else {
        sizes
    };
    let bw = triad_bandwidth();
    println!("kind,algorithm,n,threads,ns_per_update,bytes_per_update,gbytes_per_s,fraction_of_triad");
    println!("triad,-,-,1,-,24,{:.3},1", bw / 1e9);
    for algorithm in [Algorithm::Deterministic, Algorithm::Stochastic] {
        for &n in &sizes {
            let mut e = engine(n, algorithm, None);
            let (sec, bytes) = time_steps(&mut e);
            let updates = 3.0 * n as f64;
            let rate = bytes / sec;
            println!(
                "step,{},{n},{},{:.3},{:.1},{:.3},{:.3}",
                algorithm,
                rayon::current_num_threads(),
                sec / updates * 1e9,
                bytes / updates,
                rate / 1e9,
                rate / bw
            );
        }
    }
    for t in [1usize, 2] {
        let n = 1_000_000;
        let mut e = engine(n, Algorithm::Deterministic, Some(t));
        let (sec, bytes) = time_steps(&mut e);
        let updates = 3.0 * n as f64;
        println!(
            "threads,deterministic,{n},{t},{:.3},{:.1},{:.3},{:.3}",
            sec / updates * 1e9,
            bytes / updates,
            bytes / sec / 1e9,
            bytes / sec / bw
        );
    }
}
