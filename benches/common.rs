//! Shared set-up of the benchmarks: engines at a steady state, the memory floor (an
//! in-place read-modify-write of two arrays, all threads) and the STREAM triad.

#![allow(dead_code)]

use aimd::{Algorithm, Engine, RunConfig, Scenario};
use rayon::prelude::*;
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

/// Bytes the floor moves per element: `x` and `xbar` each read once and written once, in
/// place (no write-allocate traffic, as in the engine's step).
pub const FLOOR_BYTES: usize = 32;

/// Elements per parallel piece of the floor: large enough that rayon's scheduling is
/// negligible, small enough that both threads get work at 10^4 agents x 3.
const FLOOR_PIECE: usize = 1 << 14;

/// What a step must at least do: read and write `x` and `xbar` in place, with all threads
/// of the current rayon pool (`x = x/2 + 1`, `xbar = xbar/2 + x`: two flops per array, so the
/// loop is bound by memory at any size beyond the caches; values settle at 2 and 4, never
/// denormal). Below `2 * FLOOR_PIECE` elements it runs on the calling thread, as the engine
/// does for small columns.
pub fn floor_rmw(x: &mut [f64], xbar: &mut [f64]) {
    fn piece(x: &mut [f64], xbar: &mut [f64]) {
        for (x, xb) in x.iter_mut().zip(xbar.iter_mut()) {
            let xn = *x * 0.5 + 1.0;
            *x = xn;
            *xb = *xb * 0.5 + xn;
        }
    }
    if x.len() < 2 * FLOOR_PIECE {
        piece(x, xbar);
    } else {
        x.par_chunks_mut(FLOOR_PIECE)
            .zip(xbar.par_chunks_mut(FLOOR_PIECE))
            .for_each(|(x, xb)| piece(x, xb));
    }
}

/// The STREAM triad with all threads of the current pool (STREAM's convention: 24 bytes per
/// element, write-allocate not counted), a second reference beside [`floor_rmw`].
pub fn triad_parallel(a: &mut [f64], b: &[f64], c: &[f64], s: f64) {
    a.par_chunks_mut(FLOOR_PIECE)
        .zip(b.par_chunks(FLOOR_PIECE))
        .zip(c.par_chunks(FLOOR_PIECE))
        .for_each(|((a, b), c)| triad(a, b, c, s));
}
