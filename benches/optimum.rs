//! The reference optimum: the exact separable fast path at 10^4 and 10^6 agents, clarabel's
//! conic solve at 60 and 10^4 agents (tourist agents, paper resources scaled to n); and for
//! coupled quadratics (`coupled_instance.rs`, dense 3 x 3 `Q_i`) the dual
//! decomposition at 10^3, 10^4 and 10^5 agents beside clarabel at 10^3 and 10^4.

mod coupled_instance;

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
            g.bench_with_input(BenchmarkId::new(method.name(), n), &n, |b, _| {
                b.iter(|| solve_with(&scenario, method, &options).expect("solves"))
            });
        }
    }
    g.finish();
}

fn optimum_coupled(c: &mut Criterion) {
    let mut g = c.benchmark_group("optimum_coupled");
    g.sample_size(10).measurement_time(Duration::from_secs(5));
    let options = SolveOptions::default();
    for (method, sizes) in [
        (OptimumMethod::Dual, &[1_000, 10_000, 100_000][..]),
        (OptimumMethod::Clarabel, &[1_000, 10_000][..]),
    ] {
        for &n in sizes {
            let scenario = coupled_instance::coupled_quadratic(n, 1);
            g.bench_with_input(BenchmarkId::new(method.name(), n), &n, |b, _| {
                b.iter(|| {
                    let o = solve_with(&scenario, method, &options).expect("solves");
                    assert!(o.success(), "{:?}", o.kkt);
                    o
                })
            });
        }
    }
    g.finish();
}

criterion_group!(benches, optimum, optimum_coupled);
criterion_main!(benches);
