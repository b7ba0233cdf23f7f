//! The `run` command as one rank of a sharded job (the `aimd-mpi` binary, or in-process
//! shards in tests): every rank reads the same scenario and runs its shard of each run; rank
//! 0 writes what `aimd-cli run` writes, from the records every rank shares and the final
//! state gathered from all.
//!
//! No rank may leave the others waiting in a collective: every stage that can fail on one
//! rank only (the arguments, reading the scenario, the memory check, the output directory,
//! the optimum, a run, writing) ends in [`Cluster::agree`], after which all ranks go on or
//! all stop.

use super::Failure;
use aimd_core::{Combine, RunResult, Shard, Trace, shard_ranges};
use std::hash::{Hash, Hasher};
use std::ops::Range;
use std::sync::Arc;

/// One process of a sharded job: its rank among `size`, and the group that combines the
/// shards' partials (an MPI communicator in `aimd-mpi`, a [`aimd_core::ThreadGroup`] in
/// tests).
#[derive(Clone)]
pub struct Cluster {
    /// This process's rank, `0..size`; rank 0 writes the results.
    pub rank: usize,
    /// The number of ranks.
    pub size: usize,
    /// Combines the ranks' partial sums; every rank calls it in the same order.
    pub group: Arc<dyn Combine>,
}

impl std::fmt::Debug for Cluster {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Cluster")
            .field("rank", &self.rank)
            .field("size", &self.size)
            .finish_non_exhaustive()
    }
}

/// A conic optimum (clarabel) is solved whole on every rank: refused beyond this many agents.
pub const MAX_CONIC_AGENTS: usize = 20_000;

/// A fingerprint of some bytes, the same in every process of the same binary.
pub(crate) fn fingerprint(parts: &[&[u8]]) -> u64 {
    let mut h = std::collections::hash_map::DefaultHasher::new();
    parts.hash(&mut h);
    h.finish()
}

impl Cluster {
    pub(crate) fn is_root(&self) -> bool {
        self.rank == 0
    }

    /// The agents of this rank, of `n`.
    pub(crate) fn agents(&self, n: usize) -> Range<usize> {
        self.agents_of(n, self.rank)
    }

    /// This rank's shard of `n` agents.
    pub(crate) fn shard(&self, n: usize) -> Shard {
        Shard {
            agents: self.agents(n),
            group: self.group.clone(),
        }
    }

    /// Whether any rank says `flag`.
    pub(crate) fn any(&self, flag: bool) -> bool {
        let mut b = [i64::from(flag)];
        self.group.sum_i64(&mut b);
        b[0] > 0
    }

    /// Every rank's outcome of `stage`: all go on only if all succeeded and all saw the
    /// same `input` (a [`fingerprint`]); otherwise all stop. A rank that failed reports its
    /// own error (prefixed with its rank unless every rank failed, when rank 0 alone reports
    /// it, as `aimd-cli` would); rank 0 names the ranks that failed; the others stop
    /// silently with the failing ranks' exit status.
    pub(crate) fn agree<T>(&self, stage: &str, r: Result<T, Failure>, input: u64) -> Result<T, Failure> {
        let (lo, hi) = ((input & 0xffff_ffff) as i64, (input >> 32) as i64);
        let mut buf = vec![0i64; self.size + 2];
        buf[self.rank] = match &r {
            Ok(_) => 0,
            Err(e) => i64::from(e.status()),
        };
        buf[self.size] = lo;
        buf[self.size + 1] = hi;
        self.group.sum_i64(&mut buf);
        let n = self.size as i64;
        // The sums equal n times this rank's value on every rank only if all are equal;
        // a second round makes every rank take the same decision.
        let differs = self.any(buf[self.size] != n * lo || buf[self.size + 1] != n * hi);
        let failed: Vec<usize> = (0..self.size).filter(|&k| buf[k] != 0).collect();
        let status = failed.iter().map(|&k| buf[k]).max().unwrap_or(2) as u8;
        match r {
            Err(e) if failed.len() == self.size => {
                if self.is_root() {
                    Err(e)
                } else {
                    Err(Failure::Quiet(e.status()))
                }
            }
            Err(e) => Err(e.on_rank(self.rank, self.size)),
            Ok(_) if !failed.is_empty() => {
                if self.is_root() {
                    let names: Vec<String> = failed.iter().map(usize::to_string).collect();
                    super::error_line(&format!(
                        "error: {stage} failed on rank {} of {} (its message above)",
                        names.join(", "),
                        self.size
                    ));
                }
                Err(Failure::Quiet(status))
            }
            Ok(_) if differs => {
                if self.is_root() {
                    Err(Failure::Input(format!(
                        "{stage}: the ranks were started with different arguments or read different scenario \
                         files; every rank of an aimd-mpi job must run the same command on the same file"
                    )))
                } else {
                    Err(Failure::Quiet(2))
                }
            }
            Ok(v) => Ok(v),
        }
    }

    /// The whole run's result from every rank's shard of it, on rank 0: the final arrays,
    /// the optimum's `x*` and the traces of all agents, bit for bit, each sent by its owner
    /// to rank 0 (one message per column, in rank order). The other ranks keep the records and counters
    /// and drop their arrays: they write nothing, and so never hold more than their shard.
    pub(crate) fn gather(&self, mut r: RunResult, traced: &[usize], m: usize) -> RunResult {
        let n = r.n_agents;
        let counts: Vec<usize> = shard_ranges(n, self.size).iter().map(Range::len).collect();
        r.demand = self.gather_columns(&std::mem::take(&mut r.demand), m, &counts);
        r.average = self.gather_columns(&std::mem::take(&mut r.average), m, &counts);
        r.gradient = self.gather_columns(&std::mem::take(&mut r.gradient), m, &counts);
        // The optimum of `optimum::solve_shard` holds each rank's part of x* (one re-solved
        // for a changing population is whole on every rank): rank 0 gathers it to write it.
        if let Some(o) = r.optimum.take() {
            let parts = self.any(o.x.len() != n * m);
            r.optimum = match parts {
                false => Some(o),
                true => match self.gather_columns(&o.x, m, &counts) {
                    x if self.is_root() => Some(Arc::new(aimd_core::Optimum { x, ..(*o).clone() })),
                    _ => Some(o),
                },
            };
        }
        let len = (r.steps as usize + 1) * m;
        let own = std::mem::take(&mut r.traces);
        let mut traces = Vec::with_capacity(traced.len());
        for &agent in traced {
            // The owner sends the trace, the others nothing.
            // (The run checked that every traced agent is one of the `n`.)
            let Some(owner) = (0..self.size).find(|&k| self.agents_of(n, k).contains(&agent)) else {
                continue;
            };
            let mut counts = vec![0; self.size];
            counts[owner] = 3 * len;
            let mut local = Vec::new();
            if owner == self.rank {
                let t = own
                    .iter()
                    .find(|t| t.agent == agent)
                    .expect("the owner traced its agent");
                local.reserve(3 * len);
                local.extend(t.demand.iter().chain(&t.average).chain(&t.gradient));
            }
            if let Some(all) = self.group.gather_f64(self.rank, &local, &counts) {
                traces.push(Trace {
                    agent,
                    demand: all[..len].to_vec(),
                    average: all[len..2 * len].to_vec(),
                    gradient: all[2 * len..].to_vec(),
                });
            }
        }
        r.traces = traces;
        r
    }

    /// The agents of rank `rank`, of `n`.
    fn agents_of(&self, n: usize, rank: usize) -> Range<usize> {
        shard_ranges(n, self.size)[rank].clone()
    }

    /// Column-major `n x m` on rank 0 from every rank's rows (column-major over its own
    /// `counts[rank]` agents), one column at a time; empty on the other ranks.
    fn gather_columns(&self, local: &[f64], m: usize, counts: &[usize]) -> Vec<f64> {
        let rows = counts[self.rank];
        let n: usize = counts.iter().sum();
        let mut out = Vec::new();
        for j in 0..m {
            let col = self
                .group
                .gather_f64(self.rank, &local[j * rows..(j + 1) * rows], counts);
            if let Some(col) = col {
                if out.is_empty() {
                    out.reserve_exact(n * m);
                }
                out.extend_from_slice(&col);
            }
        }
        out
    }
}
