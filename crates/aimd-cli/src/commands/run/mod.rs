//! `aimd-cli run`: every run of a scenario file (or its sweep), results written, a summary
//! table printed.

mod args;
mod job;
mod optimum;
mod prepare;
mod sweep;

pub(crate) use args::RunArgs;
pub(crate) use prepare::prepare;

use crate::cluster::Cluster;
use crate::failure::Failure;
use crate::out_dir::create_out_dir;
use crate::progress::Mode;
use crate::{signals, staged, table};
use aimd_core::{NamedRun, Simulation};
use job::Job;

/// Carries out `run` (on one rank of a sharded job when `cluster` is given).
pub(crate) fn run(args: &RunArgs, cluster: Option<&Cluster>) -> Result<(), Failure> {
    args.format.check_built()?;
    signals::install_signal_handler();
    // In a sharded job rank 0 alone reports; every other rank is quiet.
    let follower;
    let args = match cluster {
        Some(c) if !c.is_root() => {
            follower = RunArgs {
                quiet: true,
                json: false,
                ..args.clone()
            };
            &follower
        }
        _ => args,
    };
    let (file, prepared) = prepare::load_runs(args, cluster)?;
    let (configs, sims): (Vec<NamedRun>, Vec<Simulation>) = prepared.into_iter().unzip();
    let out_dir = args.out_dir();
    if let Some(spec) = &file.sweep {
        return sweep::run_sweep(args, &file, spec, configs[0].config.clone(), &out_dir);
    }
    let job = Job {
        args,
        cluster,
        root: cluster.is_none_or(Cluster::is_root),
        file: &file,
        out_dir: &out_dir,
        mode: Mode::pick(args.quiet),
    };
    let made = configs.iter().filter(|_| job.root).try_for_each(|run| {
        let dir = out_dir.join(&run.name);
        create_out_dir(&dir)?;
        // What a run killed while writing left behind.
        staged::remove_stale_temporaries(&dir);
        Ok(())
    });
    job.agreed("creating the output directories", made)?;
    job.announce(configs.len());
    let optima = job.solve_optima(&configs)?;
    let mut table = table::Table::new(args.json);
    let mut failures = Vec::new();
    for (run, sim) in configs.iter().zip(sims) {
        if job.interrupted() {
            break;
        }
        job.run_one(run, sim, &optima, &mut table, &mut failures)?;
    }
    if job.root {
        table.finish();
    }
    if job.interrupted() {
        return Err(Failure::Interrupted);
    }
    if !failures.is_empty() {
        let msg = format!(
            "{} of {} runs failed: {}",
            failures.len(),
            configs.len(),
            failures.join(", ")
        );
        return Err(if job.root { Failure::Run(msg) } else { Failure::Quiet(1) });
    }
    Ok(())
}
