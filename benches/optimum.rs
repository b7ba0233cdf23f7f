//! The reference optimum: the exact separable fast path at 10^4 and 10^6 agents, clarabel's
//! conic solve at 60 and 10^4 agents (tourist agents, paper resources scaled to n).

use aimd::optimum::{SolveOptions, solve_with};
use aimd::{OptimumMethod, Scenario};
use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use std::time::Duration;

fn optimum(c: &mut Criterion) {
    let mut g = c.benchmark_group("optimum");
    g.sample_size(10).measurement_time(Duration::from_secs(5));
    let options = SolveOptions::default();
    for (method, sizes) in [
        (OptimumMethod::Separable, [10_000, 1_000_000]),
        (OptimumMethod::Clarabel, [60, 10_000]),
    ] {
        for n in sizes {
            let scenario = Scenario::paper_scaled(n, 1).expect("valid");
            let name = format!("{method:?}").to_lowercase();
            g.bench_with_input(BenchmarkId::new(name, n), &n, |b, _| {
                b.iter(|| solve_with(&scenario, method, &options).expect("solves"))
            });
        }
    }
    g.finish();
}

criterion_group!(benches, optimum);
criterion_main!(benches);
