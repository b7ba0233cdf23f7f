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
use aimd_core::Combine;
use mpi::Threading;
use mpi::collective::SystemOperation;
use mpi::topology::SimpleCommunicator;
use mpi::traits::*;
use std::io::Write;
use std::process::ExitCode;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

/// `MPI_COMM_WORLD` as the engine's [`Combine`].
struct World {
    comm: SimpleCommunicator,
    ints: Mutex<Vec<i64>>,
    floats: Mutex<Vec<f64>>,
    calls: AtomicU64,
    /// `(rank, call)`: panic there (a test of the abort path).
    inject: Option<(usize, u64)>,
    rank: usize,
}

// SAFETY: MPI is initialised with at least MPI_THREAD_SERIALIZED (checked in `main`), so MPI
// may be called from any thread as long as calls do not overlap. Every call goes through
// `sum_i64`/`max_f64`, which hold a lock for the whole call, so they never overlap.
#[allow(unsafe_code)]
unsafe impl Sync for World {}
// SAFETY: as above; the communicator handle is a plain value valid on every thread.
#[allow(unsafe_code)]
unsafe impl Send for World {}

impl World {
    fn tick(&self) {
        let call = self.calls.fetch_add(1, Ordering::Relaxed) + 1;
        if self.inject == Some((self.rank, call)) {
            panic!("injected failure (AIMD_MPI_INJECT_PANIC) at reduction {call}");
        }
    }
}

impl Combine for World {
    fn sum_i64(&self, buf: &mut [i64]) {
        let mut send = self.ints.lock().unwrap_or_else(|e| e.into_inner());
        self.tick();
        send.clear();
        send.extend_from_slice(buf);
        self.comm.all_reduce_into(&send[..], buf, SystemOperation::sum());
    }

    fn max_f64(&self, buf: &mut [f64]) {
        let mut send = self.floats.lock().unwrap_or_else(|e| e.into_inner());
        self.tick();
        send.clear();
        send.extend_from_slice(buf);
        self.comm.all_reduce_into(&send[..], buf, SystemOperation::max());
    }
}

fn inject() -> Option<(usize, u64)> {
    let v = std::env::var("AIMD_MPI_INJECT_PANIC").ok()?;
    let (r, c) = v.split_once(':')?;
    Some((r.trim().parse().ok()?, c.trim().parse().ok()?))
}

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
        eprintln!(
            "aimd-mpi: rank {rank} of {size}: internal error: {info}\nThis is a bug; please report it with the \
             scenario file. Aborting every rank."
        );
        let _ = std::io::stderr().flush();
        // The other ranks would wait for this one forever.
        SimpleCommunicator::world().abort(70);
    }));
    let group = Arc::new(World {
        comm: world,
        ints: Mutex::new(Vec::new()),
        floats: Mutex::new(Vec::new()),
        calls: AtomicU64::new(0),
        inject: inject(),
        rank,
    });
    let code = main_sharded(std::env::args_os(), Cluster { rank, size, group });
    drop(universe); // MPI_Finalize
    ExitCode::from(code)
}
