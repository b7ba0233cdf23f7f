//! Engine side of the performance table (`benches/compare.sh` runs this and the numpy
//! baseline): nanoseconds per agent-resource-step of D-AIMD and S-AIMD at a steady state,
//! the bytes each step must move (from the layout and the events that occurred), and beside
//! every engine number the memory floor measured in the same process on the same number of
//! threads and the same array size: an in-place read-modify-write of `x` and `xbar`
//! (`3n` elements each, 32 bytes per element; `benches/common.rs`). `engine_over_floor` is
//! the engine's time per update over the floor's time per element (1 would be a step that
//! only moves its state); `fraction_of_floor` compares bandwidths, counting the bytes the
//! step must move (`bytes_per_update / ns_per_update` over `32 / floor_ns`). The STREAM
//! triad (all threads, 24 bytes per element) is printed as a second reference.
//!
//! Rows `delay_1` and `delay_4` time D-AIMD at 10^6 agents with feedback delay 1 (the paper's)
//! and 4, alternated in the same run: with `d = 4` the engine advances blocks of 4 steps in one
//! pass over the state (`Engine::step_block`, same numbers); `delay_ratio` is d = 4 over d = 1.
//!
//! `cargo run --release --example bench_table [-- n1 n2 ...]` prints CSV on stdout;
//! `... -- delay` prints the triad and the delay rows only.

#[path = "../benches/common.rs"]
mod common;

use aimd::{Algorithm, Engine, RunConfig, Scenario};
use common::{FLOOR_BYTES, TRIAD_LEN, floor_rmw, triad_parallel};
use std::sync::Arc;
use std::time::Instant;

const REPS: usize = 7;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn engine(n: usize, algorithm: Algorithm, threads: Option<usize>) -> Engine {
    engine_with_delay(n, algorithm, threads, 1)
}

/// The engine at step 200 (a steady state), with feedback delay `delay`.
fn engine_with_delay(n: usize, algorithm: Algorithm, threads: Option<usize>, delay: usize) -> Engine {
    let scenario = Arc::new(Scenario::paper_scaled(n, 1).expect("valid"));
    let mut c = RunConfig::new(algorithm, 1);
    c.threads = threads;
    c.seed = 7;
    c.optimum = None;
    c.delay = delay;
    let mut e = Engine::new(scenario, &c).expect("valid");
    advance(&mut e, 200);
    e
}

/// `steps` steps, in blocks where the engine can (`Engine::step_block`).
fn advance(e: &mut Engine, steps: u64) {
    let mut done = 0;
    while done < steps {
        done += e.step_block(steps - done).expect("finite");
    }
}

/// Bytes a step must move per agent and resource: read and write `x` and `xbar` (32 bytes);
/// on a decrease also read the costs' data for the resource (`gradient_bytes_per_agent`: the
/// agent's 4-byte code for tourist costs, 8 bytes per coefficient slot for costs given as terms).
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

/// Repetitions per timing so that one timing covers about 3x10^7 updates.
fn reps_for(n: usize) -> u64 {
    ((3e7 / (3.0 * n as f64)) as u64).clamp(5, 20_000)
}

/// Median seconds per step over `REPS` repetitions of `k` steps, and bytes per step.
fn time_steps(e: &mut Engine) -> (f64, f64) {
    let n = e.scenario().n_agents();
    let k = reps_for(n);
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

/// Median seconds per element of the floor over `3n`-element arrays, in `pool` (or the
/// global pool), timed like [`time_steps`].
fn floor_seconds(n: usize, pool: Option<&rayon::ThreadPool>) -> f64 {
    let len = 3 * n;
    let (mut x, mut xbar) = (vec![0.0f64; len], vec![0.0f64; len]);
    let k = reps_for(n);
    let mut run = || {
        let mut secs = Vec::new();
        for _ in 0..10 {
            floor_rmw(&mut x, &mut xbar); // warm-up: pages touched, caches filled
        }
        for _ in 0..REPS {
            let t = Instant::now();
            for _ in 0..k {
                floor_rmw(std::hint::black_box(&mut x), std::hint::black_box(&mut xbar));
            }
            secs.push(t.elapsed().as_secs_f64() / (k as f64 * len as f64));
        }
        median(secs)
    };
    match pool {
        Some(p) => p.install(run),
        None => run(),
    }
}

/// STREAM triad bandwidth (bytes per second, 24 per element), all threads.
fn triad_bandwidth() -> f64 {
    let (mut a, b, c) = (
        vec![0.0f64; TRIAD_LEN],
        vec![1.0f64; TRIAD_LEN],
        vec![2.0f64; TRIAD_LEN],
    );
    let mut secs = Vec::new();
    for r in 0..REPS {
        let s = 0.5 + r as f64;
        let t = Instant::now();
        triad_parallel(&mut a, &b, &c, s);
        secs.push(t.elapsed().as_secs_f64());
        std::hint::black_box(&a);
    }
    24.0 * TRIAD_LEN as f64 / median(secs)
}

/// One CSV row: the engine's time and bytes per update against the floor's time per element.
fn row(kind: &str, algorithm: Algorithm, n: usize, threads: usize, sec: f64, bytes: f64, floor: f64) {
    let updates = 3.0 * n as f64;
    let ns = sec / updates * 1e9;
    let per_update = bytes / updates;
    let floor_ns = floor * 1e9;
    println!(
        "{kind},{algorithm},{n},{threads},{ns:.3},{per_update:.1},{:.3},{floor_ns:.3},{:.2},{:.2}",
        bytes / sec / 1e9,
        ns / floor_ns,
        (per_update / ns) / (FLOOR_BYTES as f64 / floor_ns),
    );
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let delay_only = args.iter().any(|a| a == "delay");
    let sizes: Vec<usize> = args
        .iter()
        .filter(|a| *a != "delay")
        .map(|s| s.parse().expect("n"))
        .collect();
    let sizes = if delay_only {
        Vec::new()
    } else if sizes.is_empty() {
        vec![60, 1_000, 10_000, 100_000, 1_000_000]
    } else {
        sizes
    };
    let bw = triad_bandwidth();
    println!(
        "kind,algorithm,n,threads,ns_per_update,bytes_per_update,gbytes_per_s,floor_ns_per_update,engine_over_floor,fraction_of_floor"
    );
    let all = rayon::current_num_threads();
    println!("triad,-,-,{all},-,24,{:.3},-,-,-", bw / 1e9);
    for algorithm in [Algorithm::Deterministic, Algorithm::Stochastic] {
        for &n in &sizes {
            let floor = floor_seconds(n, None);
            let mut e = engine(n, algorithm, None);
            let (sec, bytes) = time_steps(&mut e);
            row("step", algorithm, n, all, sec, bytes, floor);
        }
    }
    if !delay_only {
        threads_rows();
    }
    delay_rows();
}

/// D-AIMD at 10^6 agents on 1 and on 2 threads.
fn threads_rows() {
    for t in [1usize, 2] {
        let n = 1_000_000;
        let pool = rayon::ThreadPoolBuilder::new().num_threads(t).build().expect("pool");
        let floor = floor_seconds(n, Some(&pool));
        let mut e = engine(n, Algorithm::Deterministic, Some(t));
        let (sec, bytes) = time_steps(&mut e);
        row("threads", Algorithm::Deterministic, n, t, sec, bytes, floor);
    }
}

/// D-AIMD at 10^6 agents on all threads with delay 1 and delay 4, timed alternately (`REPS`
/// rounds of `reps_for` steps each), and the ratio of the medians.
fn delay_rows() {
    let n = 1_000_000;
    let all = rayon::current_num_threads();
    let floor = floor_seconds(n, None);
    let mut e1 = engine_with_delay(n, Algorithm::Deterministic, None, 1);
    let mut e4 = engine_with_delay(n, Algorithm::Deterministic, None, 4);
    assert_eq!(
        (e1.block_steps(), e4.block_steps()),
        (1, 4),
        "blocks of 4 steps at d = 4"
    );
    let k = reps_for(n).next_multiple_of(4);
    let (before1, before4) = (e1.events().to_vec(), e4.events().to_vec());
    let (mut s1, mut s4) = (Vec::new(), Vec::new());
    for _ in 0..REPS {
        for (e, secs) in [(&mut e1, &mut s1), (&mut e4, &mut s4)] {
            let t = Instant::now();
            advance(e, k);
            secs.push(t.elapsed().as_secs_f64() / k as f64);
        }
    }
    let during =
        |e: &Engine, before: &[u64]| -> Vec<u64> { e.events().iter().zip(before).map(|(a, b)| a - b).collect() };
    let steps = k * REPS as u64;
    let (sec1, sec4) = (median(s1), median(s4));
    row(
        "delay_1",
        Algorithm::Deterministic,
        n,
        all,
        sec1,
        bytes_per_step(&e1, &during(&e1, &before1), steps),
        floor,
    );
    row(
        "delay_4",
        Algorithm::Deterministic,
        n,
        all,
        sec4,
        bytes_per_step(&e4, &during(&e4, &before4), steps),
        floor,
    );
    println!(
        "delay_ratio,{},{n},{all},{:.3},-,-,-,-,-",
        Algorithm::Deterministic,
        sec4 / sec1
    );
}
