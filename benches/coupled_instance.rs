//! The coupled-quadratic instance of the optimum benchmarks, shared by `benches/optimum.rs`
//! and `crates/aimd-core/examples/coupled_optimum.rs` (which includes this file by path).

use aimd_core::Scenario;

/// The coupled-quadratic benchmark instance: `n` agents over 3 resources with `f_i(x) =
/// 0.5 x' Q_i x + q_i' x`, `Q_i = A A' / 3 + d I` (`A` with entries `U(-1, 1)`, `d =
/// U(0.5, 2)`: dense, symmetric positive definite, condition numbers up to about 10), `q_ij =
/// U(0, 1)`, in 10 % of the entries `U(5, 20)` (such agents get nothing of that resource),
/// capacities `U(0.5, 1.5) n`. Well scaled: every agent's share is of order 1.
pub fn coupled_quadratic(n: usize, seed: u64) -> Scenario {
    use rand::{RngExt, SeedableRng};
    let m = 3;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut q_mat = Vec::with_capacity(n * m * m);
    let mut q_lin = Vec::with_capacity(n * m);
    for _ in 0..n {
        let a: Vec<f64> = (0..m * m).map(|_| rng.random_range(-1.0..1.0)).collect();
        let d = rng.random_range(0.5..2.0);
        let start = q_mat.len();
        for r in 0..m {
            for c in 0..m {
                let v: f64 = (0..m).map(|k| a[r * m + k] * a[c * m + k]).sum::<f64>() / 3.0;
                q_mat.push(if r == c { v + d } else { v });
            }
        }
        // Exactly symmetric (the sums above are, up to rounding order).
        for r in 0..m {
            for c in 0..r {
                q_mat[start + r * m + c] = q_mat[start + c * m + r];
            }
        }
        for _ in 0..m {
            q_lin.push(if rng.random_bool(0.1) {
                rng.random_range(5.0..20.0)
            } else {
                rng.random_range(0.0..1.0)
            });
        }
    }
    let costs = aimd_core::CoupledQuadratic::new(n, m, q_mat, q_lin).expect("SPD by construction");
    let resources = (0..m)
        .map(|j| {
            let c = n as f64 * rng.random_range(0.5..1.5);
            aimd_core::Resource::new(format!("R{j}"), c, 0.01, 0.5, 0.1).expect("valid")
        })
        .collect();
    Scenario::new(resources, aimd_core::Agents::quadratic(costs)).expect("valid")
}
