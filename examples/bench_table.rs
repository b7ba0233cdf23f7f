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
//! Every comparison is paired: each of `REPS` rounds times the floor and then the engines it
//! compares (D-AIMD and S-AIMD of one size; 1 and 2 threads; delay 1 and delay 4), one right
//! after the other, and a ratio is the median over rounds of the ratio within a round. On a
//! shared host the memory bandwidth drifts by a third within a minute; two timings far apart
//! would compare the host's moods, not the engines.
//!
//! Rows: `step` (each size, D-AIMD and S-AIMD on all threads) with
//! `stochastic_over_deterministic`; `threads` (D-AIMD at 10^6 on 1 and 2 threads) with
//! `threads_speedup` (1 thread's time over 2 threads'); `delay_1` and `delay_4` (D-AIMD at
//! 10^6 agents with feedback delay 1, the paper's, and 4: with `d = 4` the engine advances
//! blocks of 4 steps in one pass over the state, `Engine::step_block`, same numbers) with
//! `delay_ratio` (d = 4 over d = 1). A ratio row has the ratio in `ns_per_update`.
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

/// The events each resource had since `before`.
fn events_since(e: &Engine, before: &[u64]) -> Vec<u64> {
    e.events().iter().zip(before).map(|(a, b)| a - b).collect()
}

/// The memory floor over `3n`-element arrays (the state of one run of `n` agents), run in
/// `pool` (or the global pool) so it has the threads of the engine it stands beside.
struct Floor<'p> {
    x: Vec<f64>,
    xbar: Vec<f64>,
    k: u64,
    pool: Option<&'p rayon::ThreadPool>,
}

impl<'p> Floor<'p> {
    fn new(n: usize, pool: Option<&'p rayon::ThreadPool>) -> Self {
        let len = 3 * n;
        let mut f = Floor {
            x: vec![0.0; len],
            xbar: vec![0.0; len],
            k: reps_for(n),
            pool,
        };
        for _ in 0..10 {
            f.sweeps(1); // warm-up: pages touched, caches filled
        }
        f
    }

    fn sweeps(&mut self, k: u64) {
        let (x, xbar) = (&mut self.x, &mut self.xbar);
        let mut run = || {
            for _ in 0..k {
                floor_rmw(std::hint::black_box(&mut *x), std::hint::black_box(&mut *xbar));
            }
        };
        match self.pool {
            Some(p) => p.install(run),
            None => run(),
        }
    }

    /// Seconds per element of one timing (`reps_for(n)` sweeps).
    fn time(&mut self) -> f64 {
        let t = Instant::now();
        self.sweeps(self.k);
        t.elapsed().as_secs_f64() / (self.k as f64 * self.x.len() as f64)
    }
}

/// Seconds per step of one timing of `k` steps (in blocks where the engine can).
fn time_engine(e: &mut Engine, k: u64) -> f64 {
    let t = Instant::now();
    advance(e, k);
    t.elapsed().as_secs_f64() / k as f64
}

/// What one engine gave over the rounds of a paired timing: seconds per step of each round,
/// its floor's seconds per element in the same round, and bytes per step over all rounds.
struct Timed {
    secs: Vec<f64>,
    floor: Vec<f64>,
    bytes: f64,
}

impl Timed {
    /// The row's numbers: the medians of the engine's and of the floor's times, and the
    /// median over rounds of the engine's time over the floor's of the same round (what the
    /// table divides by the floor is that paired ratio: the host's bandwidth drifts by a
    /// third within a minute, more than the engine's time does between two neighbouring
    /// timings).
    fn medians(&self) -> (f64, f64, f64) {
        let ratios = self.secs.iter().zip(&self.floor).map(|(s, f)| s / f).collect();
        (median(self.secs.clone()), median(self.floor.clone()), median(ratios))
    }
}

/// `REPS` rounds, each timing the floor and then every engine for `k` steps, so that every
/// engine is compared with the floor and with the others in the same seconds. The engines
/// run their own threads; engine `i` is compared with `floors[which[i]]` (one floor serves
/// every engine of its size and threads).
fn paired(engines: &mut [&mut Engine], floors: &mut [&mut Floor<'_>], which: &[usize], k: u64) -> Vec<Timed> {
    let before: Vec<Vec<u64>> = engines.iter().map(|e| e.events().to_vec()).collect();
    let mut out: Vec<Timed> = engines
        .iter()
        .map(|_| Timed {
            secs: Vec::new(),
            floor: Vec::new(),
            bytes: 0.0,
        })
        .collect();
    for _ in 0..REPS {
        let f: Vec<f64> = floors.iter_mut().map(|f| f.time()).collect();
        for (i, e) in engines.iter_mut().enumerate() {
            out[i].secs.push(time_engine(e, k));
            out[i].floor.push(f[which[i]]);
        }
    }
    for (i, e) in engines.iter().enumerate() {
        out[i].bytes = bytes_per_step(e, &events_since(e, &before[i]), k * REPS as u64);
    }
    out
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

/// One CSV row: the engine's time and bytes per update against the floor's time per element
/// (`engine_over_floor` and `fraction_of_floor` from the ratio paired within rounds).
fn row(kind: &str, algorithm: Algorithm, n: usize, threads: usize, t: &Timed) {
    let (sec, floor, ratio) = t.medians();
    let updates = 3.0 * n as f64;
    let ns = sec / updates * 1e9;
    let per_update = t.bytes / updates;
    let over = ratio / updates;
    println!(
        "{kind},{algorithm},{n},{threads},{ns:.3},{per_update:.1},{:.3},{:.3},{over:.2},{:.2}",
        per_update / ns,
        floor * 1e9,
        per_update / (FLOOR_BYTES as f64 * over),
    );
}

/// A row of ratios between two engines' times, the median over rounds of the ratio within
/// each round (`numerator / denominator`).
fn ratio_row(kind: &str, n: usize, threads: usize, num: &Timed, den: &Timed) {
    let r: Vec<f64> = num.secs.iter().zip(&den.secs).map(|(a, b)| a / b).collect();
    println!("{kind},-,{n},{threads},{:.3},-,-,-,-,-", median(r));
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
    for &n in &sizes {
        let mut floor = Floor::new(n, None);
        let mut d = engine(n, Algorithm::Deterministic, None);
        let mut s = engine(n, Algorithm::Stochastic, None);
        let t = paired(&mut [&mut d, &mut s], &mut [&mut floor], &[0, 0], reps_for(n));
        row("step", Algorithm::Deterministic, n, all, &t[0]);
        row("step", Algorithm::Stochastic, n, all, &t[1]);
        ratio_row("stochastic_over_deterministic", n, all, &t[1], &t[0]);
    }
    if !delay_only {
        threads_rows();
    }
    delay_rows();
}

/// D-AIMD at 10^6 agents on 1 and on 2 threads, alternated in each round with the floor on
/// the same threads, and the speed-up (1 thread's time over 2 threads', paired by round).
fn threads_rows() {
    let n = 1_000_000;
    let pools: Vec<rayon::ThreadPool> = [1usize, 2]
        .iter()
        .map(|&t| rayon::ThreadPoolBuilder::new().num_threads(t).build().expect("pool"))
        .collect();
    let (mut f1, mut f2) = (Floor::new(n, Some(&pools[0])), Floor::new(n, Some(&pools[1])));
    let mut e1 = engine(n, Algorithm::Deterministic, Some(1));
    let mut e2 = engine(n, Algorithm::Deterministic, Some(2));
    let t = paired(&mut [&mut e1, &mut e2], &mut [&mut f1, &mut f2], &[0, 1], reps_for(n));
    row("threads", Algorithm::Deterministic, n, 1, &t[0]);
    row("threads", Algorithm::Deterministic, n, 2, &t[1]);
    ratio_row("threads_speedup", n, 2, &t[0], &t[1]);
}

/// D-AIMD at 10^6 agents on all threads with delay 1 and delay 4, alternated in each round
/// with the floor, and d = 4 over d = 1 paired by round.
fn delay_rows() {
    let n = 1_000_000;
    let all = rayon::current_num_threads();
    let mut floor = Floor::new(n, None);
    let mut e1 = engine_with_delay(n, Algorithm::Deterministic, None, 1);
    let mut e4 = engine_with_delay(n, Algorithm::Deterministic, None, 4);
    assert_eq!(
        (e1.block_steps(), e4.block_steps()),
        (1, 4),
        "blocks of 4 steps at d = 4"
    );
    let k = reps_for(n).next_multiple_of(4);
    let t = paired(&mut [&mut e1, &mut e4], &mut [&mut floor], &[0, 0], k);
    row("delay_1", Algorithm::Deterministic, n, all, &t[0]);
    row("delay_4", Algorithm::Deterministic, n, all, &t[1]);
    ratio_row("delay_ratio", n, all, &t[1], &t[0]);
}
