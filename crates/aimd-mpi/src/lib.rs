//! `MPI_COMM_WORLD` as the engine's [`aimd_core::Combine`], for the `aimd-mpi` binary and
//! its benchmark (`aimd-mpi-bench`). Everything here needs the `mpi` feature.
#![cfg(feature = "mpi")]

use aimd_core::Combine;
use mpi::collective::SystemOperation;
use mpi::topology::SimpleCommunicator;
use mpi::traits::*;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};

/// `MPI_COMM_WORLD` as the engine's [`Combine`]: integer `MPI_SUM` (the exact limbs) and
/// `MPI_MAX`, one call at a time.
pub struct World {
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

    /// Point-to-point to rank 0, one message per rank received in rank order straight into
    /// its place: no rank but 0 holds more than its own values.
    fn gather_f64(&self, shard: usize, local: &[f64], counts: &[usize]) -> Option<Vec<f64>> {
        // The same lock as `max_f64`: MPI calls never overlap.
        let _serial = self.floats.lock().unwrap_or_else(|e| e.into_inner());
        self.tick();
        const TAG: i32 = 15;
        if shard != 0 {
            if !local.is_empty() {
                self.comm.process_at_rank(0).send_with_tag(local, TAG);
            }
            return None;
        }
        let total: usize = counts.iter().sum();
        let mut out = vec![0.0; total];
        out[..local.len()].copy_from_slice(local);
        let mut at = counts[0];
        for (rank, &c) in counts.iter().enumerate().skip(1) {
            if c > 0 {
                self.comm
                    .process_at_rank(rank as i32)
                    .receive_into_with_tag(&mut out[at..at + c], TAG);
            }
            at += c;
        }
        Some(out)
    }
}

/// `AIMD_MPI_INJECT_PANIC=RANK:CALL` (tests): panic on rank RANK at its CALL-th reduction.
pub fn inject_from_env() -> Option<(usize, u64)> {
    let v = std::env::var("AIMD_MPI_INJECT_PANIC").ok()?;
    let (r, c) = v.split_once(':')?;
    Some((r.trim().parse().ok()?, c.trim().parse().ok()?))
}

impl World {
    /// The world communicator of an initialised MPI (`rank` is this process's), panicking
    /// at reduction `inject.1` on rank `inject.0` when given (a test of the abort path).
    pub fn new(comm: SimpleCommunicator, inject: Option<(usize, u64)>) -> Self {
        let rank = comm.rank() as usize;
        Self {
            comm,
            ints: Mutex::new(Vec::new()),
            floats: Mutex::new(Vec::new()),
            calls: AtomicU64::new(0),
            inject,
            rank,
        }
    }

    /// The communicator.
    pub fn comm(&self) -> &SimpleCommunicator {
        &self.comm
    }
}
