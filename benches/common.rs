//! Shared set-up of the benchmarks: engines at a steady state, the memory-floor triad.

#![allow(dead_code)]

use aimd::{Algorithm, Engine, RunConfig, Scenario};
use std::sync::Arc;

/// Steps run before timing, so every resource oscillates around its capacity.
pub const WARM_UP_STEPS: u64 = 200;

/// An engine over `n` tourist agents (paper resources scaled to `n`), warmed up.
pub fn steady_engine(n: usize, algorithm: Algorithm, threads: Option<usize>) -> Engine {
    let scenario = Arc::new(Scenario::paper_scaled(n, 1).expect("valid scenario"));
    let mut config = RunConfig::new(algorithm, 1);
    config.threads = threads;
    config.seed = 7;
    config.optimum = None;
    let mut engine = Engine::new(scenario, &config).expect("valid engine");
    for _ in 0..WARM_UP_STEPS {
        engine.step().expect("finite");
    }
    engine
}

/// Population sizes of the scaling benchmarks (10^7 with `AIMD_BENCH_HUGE=1`).
pub fn sizes() -> Vec<usize> {
    let mut v = vec![1_000, 10_000, 100_000, 1_000_000];
    if std::env::var_os("AIMD_BENCH_HUGE").is_some_and(|v| v == "1") {
        v.push(10_000_000);
    }
    v
}

/// The STREAM triad `a[i] = b[i] + s * c[i]`: 24 bytes moved per element (two reads, one
/// write, write-allocate not counted), the yardstick for a memory-bound step.
pub fn triad(a: &mut [f64], b: &[f64], c: &[f64], s: f64) {
    for ((a, b), c) in a.iter_mut().zip(b).zip(c) {
        *a = b + s * c;
    }
}

/// Elements of the triad arrays: 3 x 64 MiB, far larger than any cache here.
pub const TRIAD_LEN: usize = 1 << 23;
