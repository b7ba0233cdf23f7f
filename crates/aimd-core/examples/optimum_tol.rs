//! How close clarabel gets to the price search at different tolerances (paper scenario).
//!
//! `cargo run --release -p aimd-core --example optimum_tol`

use aimd_core::optimum::{self, SolveOptions};
use aimd_core::{Agents, OptimumMethod, Resource, Scenario, SeparablePolynomial, Term};

/// Six agents on one resource, `c_i x^2` or `c_i x^2.5`, one of them with a large linear term.
fn small() -> Result<Scenario, aimd_core::AimdError> {
    let n = 6;
    let mut terms: Vec<Term> = (0..n)
        .map(|i| Term {
            agent: i,
            resource: 0,
            coef: 1.0 + i as f64 * 0.1,
            power: if i % 2 == 0 { 2.0 } else { 2.5 },
        })
        .collect();
    terms.push(Term {
        agent: 0,
        resource: 0,
        coef: 1000.0,
        power: 1.0,
    });
    let f = SeparablePolynomial::from_terms(n, 1, &terms)?;
    Scenario::new(vec![Resource::new("R", 5.0, 0.01, 0.5, 0.1)?], Agents::separable(f))
}

fn main() -> Result<(), aimd_core::AimdError> {
    let verbose = std::env::args().any(|a| a == "--verbose");
    let s = if std::env::args().any(|a| a == "small") {
        small()?
    } else {
        Scenario::paper(1)?
    };
    let fast = optimum::solve(&s, OptimumMethod::Separable)?;
    let scale = fast.x.iter().fold(0.0f64, |a, v| a.max(*v));
    for tol in [1e-8, 1e-9, 1e-10, 1e-11, 1e-12, 1e-13] {
        let opts = SolveOptions {
            tolerance: tol,
            verbose,
            ..SolveOptions::default()
        };
        match optimum::solve_with(&s, OptimumMethod::Clarabel, &opts) {
            Ok(o) => {
                let dx = o.x.iter().zip(&fast.x).fold(0.0f64, |a, (p, q)| a.max((p - q).abs())) / scale;
                let dobj = (o.objective / fast.objective - 1.0).abs();
                println!(
                    "tol {tol:e}: dx {dx:.2e} dobj {dobj:.2e} iterations {} seconds {:.3} warning {:?}",
                    o.iterations, o.seconds, o.warning
                );
            }
            Err(e) => println!("tol {tol:e}: {e}"),
        }
    }
    Ok(())
}
