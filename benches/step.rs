//! One engine step over up to a million agents (and 10^7 with `AIMD_BENCH_HUGE=1`), the
//! thread speed-up at 10^6, the paper scenario end to end, and beside them, in the same
//! process, the memory floor: `floor` reads and writes two arrays of the run's size
//! (`3n` elements each) in place with all threads, which is the least a step must do; the
//! STREAM triad (`triad`, all threads) is a second reference. Throughput is agent-resource
//! updates per second (for `floor`: elements, one per agent-resource).

mod common;

use aimd::{Algorithm, RunConfig, Scenario, simulate};
use common::{TRIAD_LEN, floor_rmw, sizes, steady_engine, triad_parallel};
use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;
use std::sync::Arc;
use std::time::Duration;

fn memory_floor(c: &mut Criterion) {
    let mut g = c.benchmark_group("floor");
    for n in sizes() {
        let len = 3 * n;
        let (mut x, mut xbar) = (vec![0.0; len], vec![0.0; len]);
        g.throughput(Throughput::Elements(len as u64));
        g.sample_size(if n >= 1_000_000 { 10 } else { 30 });
        g.measurement_time(Duration::from_secs(if n >= 1_000_000 { 4 } else { 2 }));
        g.bench_with_input(BenchmarkId::new("rmw-x-xbar", n), &n, |b, _| {
            b.iter(|| floor_rmw(black_box(&mut x), black_box(&mut xbar)))
        });
    }
    g.finish();
    let mut g = c.benchmark_group("triad");
    g.sample_size(10).measurement_time(Duration::from_secs(3));
    g.throughput(Throughput::Bytes((24 * TRIAD_LEN) as u64));
    let (mut a, b, cc) = (vec![0.0; TRIAD_LEN], vec![1.0; TRIAD_LEN], vec![2.0; TRIAD_LEN]);
    g.bench_function("a=b+s*c", |bench| {
        bench.iter(|| triad_parallel(black_box(&mut a), &b, &cc, black_box(0.5)))
    });
    g.finish();
}

fn step(c: &mut Criterion) {
    let mut g = c.benchmark_group("step");
    for algorithm in [Algorithm::Deterministic, Algorithm::Stochastic] {
        for n in sizes() {
            let mut engine = steady_engine(n, algorithm, None);
            g.throughput(Throughput::Elements((n * 3) as u64));
            g.sample_size(if n >= 1_000_000 { 10 } else { 30 });
            g.measurement_time(Duration::from_secs(if n >= 1_000_000 { 4 } else { 2 }));
            g.bench_with_input(BenchmarkId::new(algorithm.name(), n), &n, |b, _| {
                b.iter(|| engine.step().expect("finite"))
            });
        }
    }
    g.finish();
}

fn threads(c: &mut Criterion) {
    let mut g = c.benchmark_group("threads");
    let n = 1_000_000;
    g.throughput(Throughput::Elements((n * 3) as u64));
    g.sample_size(10).measurement_time(Duration::from_secs(4));
    for t in [1usize, 2] {
        let mut engine = steady_engine(n, Algorithm::Deterministic, Some(t));
        g.bench_with_input(BenchmarkId::new("deterministic-1e6", t), &t, |b, _| {
            b.iter(|| engine.step().expect("finite"))
        });
        // The floor on the same number of threads.
        let pool = rayon::ThreadPoolBuilder::new().num_threads(t).build().expect("pool");
        let (mut x, mut xbar) = (vec![0.0; 3 * n], vec![0.0; 3 * n]);
        g.bench_with_input(BenchmarkId::new("floor-1e6", t), &t, |b, _| {
            b.iter(|| pool.install(|| floor_rmw(black_box(&mut x), black_box(&mut xbar))))
        });
    }
    g.finish();
}

fn paper(c: &mut Criterion) {
    let mut g = c.benchmark_group("paper");
    g.sample_size(20);
    let scenario = Arc::new(Scenario::paper(1).expect("valid"));
    // As a user runs it: simulate() with metrics recorded once, at the end (no optimum).
    let mut config = RunConfig::new(Algorithm::Deterministic, 10_000);
    config.record_every = 10_000;
    config.optimum = None;
    g.bench_function("d-aimd-60x10000", |b| {
        b.iter(|| simulate(&scenario, &config).expect("runs"))
    });
    // The default recording cadence (every 10 steps: 1,000 records of 60 agents).
    let mut recorded = config.clone();
    recorded.record_every = 10;
    g.bench_function("d-aimd-60x10000-recorded", |b| {
        b.iter(|| simulate(&scenario, &recorded).expect("runs"))
    });
    g.finish();
}

criterion_group!(benches, memory_floor, step, threads, paper);
criterion_main!(benches);
