//! Rust side of the coupled-quadratic optimum comparison (`benches/coupled.sh` runs this and
//! the CVXPY model): for each `n`, the instance `benches/coupled_instance.rs`'s
//! `coupled_quadratic(n, 1)`
//! solved by the dual decomposition and by clarabel's conic program, the median wall time
//! of `repeats` solves each, the objective and the largest KKT residual. With `--dump DIR`
//! it also writes each instance as raw little-endian f64 (`DIR/n<N>_Q.f64`: the `n` row-major
//! 3 x 3 blocks; `_q.f64`: `n x 3` agent-major; `_C.f64`: the 3 capacities) for the CVXPY
//! script to solve the very same problem.
//!
//! `cargo run --release -p aimd-core --example coupled_optimum -- [--dump DIR] [--clarabel-max N] n1 n2 ...`
//! prints CSV on stdout: `n,method,median_s,repeats,iterations,objective,max_kkt`
//! (`iterations`: the dual method's passes over the agents, clarabel's interior-point
//! iterations).

#[path = "../../../benches/coupled_instance.rs"]
mod coupled_instance;

use aimd_core::optimum::{self, SolveOptions};
use aimd_core::{CostModel, OptimumMethod};
use std::io::Write;
use std::time::Instant;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn write_f64(path: &std::path::Path, values: impl Iterator<Item = f64>) -> std::io::Result<()> {
    let mut out = std::io::BufWriter::new(std::fs::File::create(path)?);
    for v in values {
        out.write_all(&v.to_le_bytes())?;
    }
    out.flush()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut dump: Option<std::path::PathBuf> = None;
    let mut clarabel_max = usize::MAX;
    let mut sizes = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--dump" => dump = Some(args.next().ok_or("--dump needs a directory")?.into()),
            "--clarabel-max" => clarabel_max = args.next().ok_or("--clarabel-max needs a number")?.parse()?,
            n => sizes.push(n.parse::<usize>()?),
        }
    }
    if sizes.is_empty() {
        sizes = vec![1_000, 10_000, 100_000];
    }
    println!("n,method,median_s,repeats,iterations,objective,max_kkt");
    let options = SolveOptions::default();
    for n in sizes {
        let s = coupled_instance::coupled_quadratic(n, 1);
        if let Some(dir) = &dump {
            std::fs::create_dir_all(dir)?;
            let CostModel::Quadratic(f) = s.agents().cost() else {
                unreachable!("coupled quadratic costs")
            };
            write_f64(
                &dir.join(format!("n{n}_Q.f64")),
                (0..n).flat_map(|i| f.q_matrix(i).to_vec()),
            )?;
            write_f64(
                &dir.join(format!("n{n}_q.f64")),
                (0..n).flat_map(|i| (0..3).map(move |j| f.q_linear(i, j))),
            )?;
            write_f64(&dir.join(format!("n{n}_C.f64")), s.capacities().into_iter())?;
        }
        for method in [OptimumMethod::Dual, OptimumMethod::Clarabel] {
            if method == OptimumMethod::Clarabel && n > clarabel_max {
                continue;
            }
            let repeats = if n <= 1_000 { 7 } else { 3 };
            let mut times = Vec::with_capacity(repeats);
            let mut last = None;
            for _ in 0..repeats {
                let t = Instant::now();
                let o = optimum::solve_with(&s, method, &options)?;
                times.push(t.elapsed().as_secs_f64());
                last = Some(o);
            }
            let o = last.expect("repeats >= 1");
            println!(
                "{n},{},{:.6},{repeats},{},{:.15e},{:.2e}",
                method.name(),
                median(times),
                o.iterations,
                o.objective,
                o.kkt.max_violation()
            );
        }
    }
    Ok(())
}
