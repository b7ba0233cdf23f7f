//! Steps `n` tourist agents (paper resources scaled to `n`) for `steps` steps with an
//! algorithm (D-AIMD unless a third argument names another: `stochastic`, `classic`) and
//! prints the events: a fixed workload for instruction counts and profiles, e.g.
//! `RAYON_NUM_THREADS=1 valgrind --tool=callgrind target/release/examples/steps 60 20000`
//! (callgrind counts instructions, which a shared machine's load does not disturb) or
//! `perf record target/release/examples/steps 1000000 300 stochastic`. A fourth argument sets
//! the feedback delay (1 unless given); with `d >= 2` the steps run in blocks of up to `d`
//! (`Engine::step_block`), e.g. `perf stat -e cache-misses target/release/examples/steps
//! 1000000 300 deterministic 4`.

use aimd::{Algorithm, Engine, RunConfig, Scenario};
use std::sync::Arc;
fn main() {
    let n: usize = std::env::args().nth(1).map_or(60, |s| s.parse().unwrap());
    let steps: u64 = std::env::args().nth(2).map_or(20_000, |s| s.parse().unwrap());
    let algorithm = std::env::args()
        .nth(3)
        .map_or(Algorithm::Deterministic, |s| Algorithm::parse(&s).unwrap());
    let delay: usize = std::env::args().nth(4).map_or(1, |s| s.parse().unwrap());
    let s = Arc::new(Scenario::paper_scaled(n, 1).unwrap());
    let mut c = RunConfig::new(algorithm, 1);
    c.optimum = None;
    c.delay = delay;
    let mut e = Engine::new(s, &c).unwrap();
    let mut done = 0;
    while done < steps {
        done += e.step_block(steps - done).unwrap();
    }
    println!("{:?}", e.events());
}
