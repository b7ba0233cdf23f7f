//! The event-rate law against the engine's counts on the paper's tourist scenarios.
//!
//! `cargo run --release -p aimd-core --example event_law -- N SEED STEPS BURN`

use aimd_core::{Algorithm, OptimumMethod, RunConfig, Scenario, optimum, predict_events, simulate};
use std::sync::Arc;

fn main() -> aimd_core::Result<()> {
    let a: Vec<u64> = std::env::args().skip(1).map(|s| s.parse().expect("integer")).collect();
    let (n, seed, steps, burn) = (a[0] as usize, a[1], a[2], a[3]);
    let s = Arc::new(Scenario::paper_scaled(n, seed)?);
    let o = optimum::solve(&s, OptimumMethod::Auto)?;
    println!("prices {:?}", o.prices);
    for alg in [Algorithm::Deterministic, Algorithm::Stochastic, Algorithm::Classic] {
        let mut c = RunConfig::new(alg, steps);
        c.seed = seed;
        c.optimum = None;
        c.record_every = burn;
        let p = predict_events(&s, &c, Some(&o))?;
        let r = simulate(&s, &c)?;
        let at = r.records.iter().find(|rec| rec.step == burn).unwrap();
        let counted: Vec<f64> = r
            .events
            .iter()
            .zip(&at.events)
            .map(|(&e, &b)| (e - b) as f64 / (steps - burn) as f64)
            .collect();
        let rel: Vec<f64> = p.rate.iter().zip(&counted).map(|(p, c)| p / c - 1.0).collect();
        println!(
            "{alg}: predicted {:.4?} counted {:.4?} rel {:+.4?} events {:?} pred {:.0?} caveats {:?}",
            p.rate, counted, rel, r.events, p.events, p.caveats
        );
    }
    Ok(())
}
