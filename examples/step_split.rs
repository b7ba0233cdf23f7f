//! Splits the time of a step at a steady state by the kind of its columns: a step in which
//! `d` of the `m` resources back off (`d` = 0: every column a pure increase) against the
//! memory floor (`benches/common.rs`, an in-place read-modify-write of `x` and `xbar`)
//! measured in the same process over the same `n m` elements, alternated with the steps.
//! Prints, per `d`, the median ns per agent-resource update and the cost of one decrease
//! column over one increase column, so one can see whether the increase pass runs at the
//! floor and what a decrease costs on top.
//!
//! `cargo run --release --example step_split [-- n [steps [algorithm]]]` (defaults 10^6,
//! 300, deterministic); `RAYON_NUM_THREADS` sets the threads.

#[path = "../benches/common.rs"]
mod common;

use aimd::{Algorithm, Engine, RunConfig, Scenario};
use common::floor_rmw;
use std::sync::Arc;
use std::time::Instant;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let mut args = std::env::args().skip(1);
    let n: usize = args.next().map_or(1_000_000, |s| s.parse().expect("n"));
    let steps: usize = args.next().map_or(300, |s| s.parse().expect("steps"));
    let algorithm = args
        .next()
        .map_or(Algorithm::Deterministic, |s| Algorithm::parse(&s).expect("algorithm"));
    let scenario = Arc::new(Scenario::paper_scaled(n, 1).expect("valid"));
    let m = scenario.n_resources();
    let mut c = RunConfig::new(algorithm, 1);
    c.seed = 7;
    c.optimum = None;
    let mut e = Engine::new(scenario, &c).expect("valid");
    for _ in 0..200 {
        e.step().expect("finite");
    }
    let len = m * n;
    let (mut x, mut xbar) = (vec![0.0f64; len], vec![0.0f64; len]);
    for _ in 0..5 {
        floor_rmw(&mut x, &mut xbar);
    }
    let mut by_kind: Vec<Vec<f64>> = vec![Vec::new(); m + 1];
    let mut floor = Vec::new();
    for _ in 0..steps {
        let t = Instant::now();
        e.step().expect("finite");
        let sec = t.elapsed().as_secs_f64();
        let d = e.last_bits().iter().filter(|&&b| b).count();
        by_kind[d].push(sec);
        let t = Instant::now();
        floor_rmw(std::hint::black_box(&mut x), std::hint::black_box(&mut xbar));
        floor.push(t.elapsed().as_secs_f64());
    }
    let ns = |s: f64| s / len as f64 * 1e9;
    let floor_ns = ns(median(floor));
    let threads = rayon::current_num_threads();
    println!("{algorithm}, n = {n}, m = {m}, {threads} thread(s), {steps} steps alternated with the floor");
    println!("floor (rmw of x, xbar): {floor_ns:.3} ns/element");
    let inc = if by_kind[0].is_empty() {
        f64::NAN
    } else {
        ns(median(by_kind[0].clone()))
    };
    for (d, t) in by_kind.iter().enumerate() {
        if t.is_empty() {
            continue;
        }
        let step_ns = ns(median(t.clone()));
        // Per column: the increase columns at `inc`, so the decrease columns share the rest.
        let dec_col = if d == 0 {
            f64::NAN
        } else {
            (step_ns * m as f64 - inc * (m - d) as f64) / d as f64
        };
        println!(
            "{d} decrease column(s): {} steps, {step_ns:.3} ns/update ({:.2} x floor); one decrease column {dec_col:.3} ns/update ({:.2} x floor)",
            t.len(),
            step_ns / floor_ns,
            dec_col / floor_ns
        );
    }
}
