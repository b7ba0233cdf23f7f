//! `aimd-mpi`: `aimd-cli run` sharded over MPI ranks.
//!
//! ```text
//! mpirun -np 8 aimd-mpi run scenario.toml --out DIR
//! ```
//!
//! Same arguments, scenario format and output layout as `aimd-cli run` (`aimd-mpi --help`).
//! Every rank reads the scenario and runs a contiguous shard of the agents (on chunk
//! boundaries); the per-step sums the control unit needs, and the metrics of every recorded
//! step, are combined with an integer `MPI_Allreduce` of exact fixed-point partials, so the
//! results are bit for bit those of `aimd-cli run` on any number of ranks. Rank 0 writes
//! them. A rank that panics aborts the whole job (`MPI_Abort`, exit status 70) with a
//! message naming it; a rank that fails otherwise makes every rank stop with an error
//! (rank 0 names the failing ranks). See docs/scale-out.md.
//!
//! For tests: `AIMD_MPI_INJECT_PANIC=RANK:CALL` makes rank RANK panic at its CALL-th
//! reduction (1-based).

use aimd_cli::{Cluster, main_sharded};
use aimd_mpi::{World, inject_from_env};
use mpi::Threading;
use mpi::topology::SimpleCommunicator;
use mpi::traits::*;
use std::io::Write;
use std::process::ExitCode;
use std::sync::Arc;

fn main() -> ExitCode {
    let Some((universe, threading)) = mpi::initialize_with_threading(Threading::Serialized) else {
        eprintln!("aimd-mpi: MPI was initialised twice");
        return ExitCode::from(1);
    };
    let world = universe.world();
    let (rank, size) = (world.rank() as usize, world.size() as usize);
    if matches!(threading, Threading::Single | Threading::Funneled) {
        eprintln!("aimd-mpi: rank {rank}: the MPI library does not support MPI_THREAD_SERIALIZED");
        return ExitCode::from(1);
    }
    std::panic::set_hook(Box::new(move |info| {
        let line = format!(
            "aimd-mpi: rank {rank} of {size}: internal error: {info}\nThis is a bug; please report it with the \
             scenario file. Aborting every rank.\n"
        );
        let _ = std::io::stderr().write_all(line.as_bytes());
        let _ = std::io::stderr().flush();
        // The other ranks would wait for this one forever.
        SimpleCommunicator::world().abort(70);
    }));
    let group = Arc::new(World::new(world, inject_from_env()));
    let code = main_sharded(std::env::args_os(), Cluster { rank, size, group });
    drop(universe); // MPI_Finalize
    ExitCode::from(code)
}
