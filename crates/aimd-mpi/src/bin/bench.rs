//! `aimd-mpi-bench`: what one step of a sharded run costs (scripts/mpi_scaling.sh).
//!
//! ```text
//! mpirun -np R aimd-mpi-bench AGENTS STEPS [weak | single]
//! ```
//!
//! Runs D-AIMD on the paper's costs scaled to AGENTS agents in all (`weak`: AGENTS per rank),
//! one worker thread per rank, no optimum and no records, and prints one JSON line from rank
//! 0: the median over steps of the time per step (the slowest rank's), the median time a
//! rank waits in the step's reduction, and the latency of the reduction alone (the step's
//! integer allreduce of 3 x 70 + 8 limbs, median of 2,000 after a barrier). The time per step
//! is `Engine::step` alone (what `aimd-cli run` spends per step between records), timed from
//! the first step (D-AIMD reaches its first event after about 20 steps).
//!
//! `single` (with `-np 1`): the same timing of the unsharded engine (`Engine::new`, no
//! reductions), what `aimd-cli` runs, so that one rank's step can be set against it in
//! the same run.

use aimd_core::{Algorithm, Combine, Engine, RunConfig, Scenario, Shard, shard_ranges};
use aimd_mpi::World;
use mpi::Threading;
use mpi::collective::SystemOperation;
use mpi::traits::*;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

/// The world, timing the time spent in each reduction.
struct Timed {
    world: World,
    nanos: AtomicU64,
}

impl Combine for Timed {
    fn sum_i64(&self, buf: &mut [i64]) {
        let t = Instant::now();
        self.world.sum_i64(buf);
        self.nanos.fetch_add(t.elapsed().as_nanos() as u64, Ordering::Relaxed);
    }
    fn max_f64(&self, buf: &mut [f64]) {
        self.world.max_f64(buf);
    }
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() -> ExitCode {
    let Some((universe, _)) = mpi::initialize_with_threading(Threading::Serialized) else {
        return ExitCode::from(1);
    };
    let world = universe.world();
    let (rank, size) = (world.rank() as usize, world.size() as usize);
    let args: Vec<String> = std::env::args().collect();
    let usage = "usage: mpirun -np R aimd-mpi-bench AGENTS STEPS [weak | single]";
    let (Some(agents), Some(steps)) = (
        args.get(1).and_then(|a| a.parse::<usize>().ok()),
        args.get(2).and_then(|a| a.parse::<u64>().ok()),
    ) else {
        if rank == 0 {
            eprintln!("{usage}");
        }
        return ExitCode::from(2);
    };
    let weak = args.get(3).is_some_and(|a| a == "weak");
    let single = args.get(3).is_some_and(|a| a == "single");
    if single && size != 1 {
        if rank == 0 {
            eprintln!("aimd-mpi-bench: single times the unsharded engine: run it with -np 1");
        }
        return ExitCode::from(2);
    }
    let n = if weak { agents * size } else { agents };
    let scenario = Arc::new(Scenario::paper_scaled(n, 1).expect("scenario"));
    let mut config = RunConfig::new(Algorithm::Deterministic, steps);
    config.optimum = None;
    config.threads = Some(1);
    let timed = Arc::new(Timed {
        world: World::new(universe.world(), None),
        nanos: AtomicU64::new(0),
    });
    let shard = Shard {
        agents: shard_ranges(n, size)[rank].clone(),
        group: timed.clone(),
    };
    let mut engine = match single {
        true => Engine::new(scenario, &config),
        false => Engine::new_shard(scenario, &config, shard),
    }
    .expect("engine");
    // Latency of the reduction alone: the step's buffer, after a barrier.
    let mut buf = vec![1i64; 3 * aimd_core::ExactSum::new().limbs().len() + 8];
    let mut send = buf.clone();
    let mut lat = Vec::with_capacity(2000);
    for _ in 0..2000 {
        world.barrier();
        let t = Instant::now();
        send.copy_from_slice(&buf);
        world.all_reduce_into(&send[..], &mut buf[..], SystemOperation::sum());
        lat.push(t.elapsed().as_secs_f64());
        buf.fill(1);
    }
    let latency = median(&mut lat);
    let (mut per_step, mut waits) = (Vec::new(), Vec::new());
    for _ in 0..steps {
        world.barrier();
        let before = timed.nanos.load(Ordering::Relaxed);
        let t = Instant::now();
        engine.step().expect("step");
        let mut dt = [t.elapsed().as_secs_f64()];
        let wait = (timed.nanos.load(Ordering::Relaxed) - before) as f64 * 1e-9;
        // The step of the job is its slowest rank's.
        let mut slowest = [0.0];
        world.all_reduce_into(&dt[..], &mut slowest[..], SystemOperation::max());
        dt[0] = slowest[0];
        per_step.push(dt[0]);
        waits.push(wait);
    }
    let (step, wait) = (median(&mut per_step), median(&mut waits));
    if rank == 0 {
        println!(
            "{{\"ranks\": {size}, \"agents\": {n}, \"agents_per_rank\": {}, \"steps\": {steps}, \"weak\": {weak}, \
             \"single\": {single}, \
             \"step_seconds\": {step:e}, \"reduce_wait_seconds\": {wait:e}, \"allreduce_latency_seconds\": \
             {latency:e}, \"ns_per_agent_step\": {:.3}}}",
            n / size,
            step * 1e9 / (n / size) as f64
        );
    }
    ExitCode::SUCCESS
}
