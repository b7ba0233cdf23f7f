//! Solves the paper scenario with both methods and prints prices, objectives and KKT residuals.
//!
//! `cargo run --release -p aimd-core --example optimum_check -- [seed]`

use aimd_core::optimum::{self, kkt_report};
use aimd_core::{OptimumMethod, Scenario};

fn main() -> Result<(), aimd_core::AimdError> {
    let seed = std::env::args()
        .nth(1)
        .map_or(1, |s| s.parse().expect("seed: an integer"));
    let s = Scenario::paper(seed)?;
    for method in [OptimumMethod::Separable, OptimumMethod::Clarabel] {
        let o = optimum::solve(&s, method)?;
        let k = kkt_report(&s, &o)?;
        println!(
            "{:<9} prices {:?} objective {:.12e} iterations {} seconds {:.4}",
            o.method.name(),
            o.prices,
            o.objective,
            o.iterations,
            o.seconds
        );
        println!("          kkt {k:?}");
        if let Some(w) = &o.warning {
            println!("          warning: {w}");
        }
    }
    Ok(())
}
