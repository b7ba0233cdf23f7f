//! Steps `n` tourist agents (paper resources scaled to `n`) for `steps` steps with an
//! algorithm (D-AIMD unless a third argument names another: `stochastic`, `classic`) and
//! prints the events: a fixed workload for instruction counts and profiles, e.g.
//! `RAYON_NUM_THREADS=1 valgrind --tool=callgrind target/release/examples/steps 60 20000`
//! (callgrind counts instructions, which a shared machine's load does not disturb) or
//! `perf record target/release/examples/steps 1000000 300 stochastic`.

use aimd::{Algorithm, Engine, RunConfig, Scenario};
use std::sync::Arc;
fn main() {
    let n: usize = std::env::args().nth(1).map_or(60, |s| s.parse().unwrap());
    let steps: u64 = std::env::args().nth(2).map_or(20_000, |s| s.parse().unwrap());
    let algorithm = std::env::args()
        .nth(3)
        .map_or(Algorithm::Deterministic, |s| Algorithm::parse(&s).unwrap());
    let s = Arc::new(Scenario::paper_scaled(n, 1).unwrap());
    let mut c = RunConfig::new(algorithm, 1);
    c.optimum = None;
    let mut e = Engine::new(s, &c).unwrap();
    for _ in 0..steps {
        e.step().unwrap();
    }
    println!("{:?}", e.events());
}
