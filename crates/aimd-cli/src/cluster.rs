//! The `run` command as one rank of a sharded job (the `aimd-mpi` binary, or in-process
//! shards in tests): every rank reads the same scenario and runs its shard of each run; rank
//! 0 writes what `aimd-cli run` writes, from the records every rank shares and the final
//! state gathered from all.
//!
//! No rank may leave the others waiting in a collective: every stage that can fail on one
//! rank only (the arguments, reading the scenario, the memory check, the output directory,
//! the optimum, a run, writing) ends in [`Cluster::agree`], after which all ranks go on or
//! all stop.

use crate::failure::Failure;
use crate::output::AgentPart;
use aimd_core::{Combine, RunResult, Scenario, Shard, Trace, shard_ranges};
use std::borrow::Cow;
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
                    crate::failure::error_line(&format!(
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

    /// What rank 0 needs besides its own shard to write a sharded run, agreed by every rank:
    /// the owner of each traced agent, how `x*` is held (each rank's part, or whole on every
    /// rank) and the totals of [`aimd_core::caveat_counts`] over all agents for the summary's
    /// predicted events. The traces and the final arrays stay with their ranks: rank 0
    /// receives them one at a time as it writes the tables ([`Cluster::trace_parts`],
    /// [`Cluster::agent_parts`], [`Cluster::send_parts`]).
    pub(crate) fn finish(&self, r: RunResult, traced: &[usize], scenario: &Scenario) -> (RunResult, ShardLayout) {
        let (n, m) = (r.n_agents, scenario.n_resources());
        // The separable optimum (`optimum::solve_shard`, and re-solved for a changing
        // population `optimum::solve_shard_participants`) holds each rank's part of x*; the
        // other methods' is whole on every rank.
        let parts = r.optimum.as_ref().is_some_and(|o| self.any(o.x.len() != n * m));
        let own = self.agents(n);
        let caveats = r.optimum.as_ref().map(|o| {
            let x = own_x(&o.x, parts, own.clone(), n, m);
            let mut buf: Vec<i64> = aimd_core::caveat_counts(scenario, &o.prices, &x)
                .iter()
                .flatten()
                .map(|&c| c as i64)
                .collect();
            self.group.sum_i64(&mut buf);
            buf.chunks(2).map(|c| [c[0] as u64, c[1] as u64]).collect()
        });
        // (The run checked that every traced agent is one of the `n`.)
        let traced = traced
            .iter()
            .filter_map(|&agent| Some((agent, (0..self.size).find(|&k| self.agents_of(n, k).contains(&agent))?)))
            .collect();
        (r, ShardLayout { parts, caveats, traced })
    }

    /// On rank 0: the traces of the traced agents in order, its own borrowed, each other one
    /// received from its owner when its turn comes. Every other rank calls
    /// [`send_parts`](Self::send_parts) meanwhile; rank 0 must take every trace and then
    /// every part of [`agent_parts`](Self::agent_parts), in that order.
    pub(crate) fn trace_parts<'a>(&'a self, r: &'a RunResult, layout: &'a ShardLayout) -> TraceParts<'a> {
        TraceParts {
            cluster: self,
            r,
            layout,
            next: 0,
        }
    }

    /// On rank 0: the final state of every rank's agents in rank order (so in agent order),
    /// its own first, then each other rank's as it is received, one at a time. Every other
    /// rank calls [`send_parts`](Self::send_parts) meanwhile; rank 0 must take every part
    /// (drop the rest after a failed write) or the senders wait for it forever.
    pub(crate) fn agent_parts<'a>(&'a self, r: &'a RunResult, layout: &'a ShardLayout) -> AgentParts<'a> {
        AgentParts {
            cluster: self,
            r,
            layout,
            ranges: shard_ranges(r.n_agents, self.size),
            next: 0,
        }
    }

    /// On every rank but 0: sends this rank's traces and then its final state to rank 0,
    /// each when its turn comes in [`trace_parts`](Self::trace_parts) and
    /// [`agent_parts`](Self::agent_parts) (the same calls in the same order on every rank).
    pub(crate) fn send_parts(&self, r: &RunResult, layout: &ShardLayout) {
        let (n, m) = (r.n_agents, r.resources.len());
        let len = 3 * (r.steps as usize + 1) * m;
        let mut local = Vec::new();
        for &(agent, owner) in &layout.traced {
            local.clear();
            if owner == self.rank {
                let t = r
                    .traces
                    .iter()
                    .find(|t| t.agent == agent)
                    .expect("the owner traced its agent");
                local.reserve(len);
                local.extend(t.demand.iter().chain(&t.average).chain(&t.gradient));
            }
            self.group.gather_f64(self.rank, &local, &only(self.size, owner, len));
        }
        let ranges = shard_ranges(n, self.size);
        let own = &ranges[self.rank];
        let x = r.optimum.as_ref().map(|o| o.x.as_slice());
        for (s, range) in ranges.iter().enumerate().skip(1) {
            let counts = only(self.size, s, range.len());
            for k in 0..arrays(x.is_some()) {
                for j in 0..m {
                    let local: &[f64] = match (s == self.rank, k) {
                        (false, _) => &[],
                        (true, 0) => column(&r.demand, j, own.len()),
                        (true, 1) => column(&r.average, j, own.len()),
                        (true, 2) => column(&r.gradient, j, own.len()),
                        (true, _) => match (x, layout.parts) {
                            (Some(x), true) => column(x, j, own.len()),
                            (Some(x), false) => &x[j * n + own.start..j * n + own.end],
                            (None, _) => &[],
                        },
                    };
                    self.group.gather_f64(self.rank, local, &counts);
                }
            }
        }
    }

    /// The agents of rank `rank`, of `n`.
    fn agents_of(&self, n: usize, rank: usize) -> Range<usize> {
        shard_ranges(n, self.size)[rank].clone()
    }
}

/// How a sharded run's `x*` and traces are held, and what the summary needs of `x*` (see
/// [`Cluster::finish`]).
pub(crate) struct ShardLayout {
    /// The traced agents in order, each with the rank that owns (and traced) it.
    pub(crate) traced: Vec<(usize, usize)>,
    /// Each rank holds its own part of `x*` (else every rank holds all of it).
    parts: bool,
    /// Per resource, the totals over all agents of [`aimd_core::caveat_counts`].
    pub(crate) caveats: Option<Vec<[u64; 2]>>,
}

/// The final arrays of a run a rank holds: demand, average, gradient and `x*` when the run
/// has an optimum.
fn arrays(optimum: bool) -> usize {
    if optimum { 4 } else { 3 }
}

/// Column `j` of a column-major array over `rows` agents.
fn column(a: &[f64], j: usize, rows: usize) -> &[f64] {
    &a[j * rows..(j + 1) * rows]
}

/// `counts` of a gather in which rank `s` alone sends `len` values.
fn only(size: usize, s: usize, len: usize) -> Vec<usize> {
    let mut counts = vec![0; size];
    counts[s] = len;
    counts
}

/// This rank's part of `x*` (agents `own` of `n`), column-major over them: `x` itself when
/// the ranks hold parts or this rank has every agent, else cut from the whole.
fn own_x(x: &[f64], parts: bool, own: Range<usize>, n: usize, m: usize) -> Cow<'_, [f64]> {
    if parts || own.len() == n {
        return Cow::Borrowed(x);
    }
    Cow::Owned(
        (0..m)
            .flat_map(|j| x[j * n + own.start..j * n + own.end].iter().copied())
            .collect(),
    )
}

/// Every rank's final state on rank 0, one rank's part at a time ([`Cluster::agent_parts`]).
pub(crate) struct AgentParts<'a> {
    cluster: &'a Cluster,
    r: &'a RunResult,
    layout: &'a ShardLayout,
    ranges: Vec<Range<usize>>,
    /// The next rank.
    next: usize,
}

impl<'a> Iterator for AgentParts<'a> {
    type Item = AgentPart<'a>;

    fn next(&mut self) -> Option<AgentPart<'a>> {
        let s = self.next;
        let range = self.ranges.get(s)?.clone();
        self.next += 1;
        let (r, c) = (self.r, self.cluster);
        let (n, m) = (r.n_agents, r.resources.len());
        if s == 0 {
            let x = r
                .optimum
                .as_ref()
                .map(|o| own_x(&o.x, self.layout.parts, range.clone(), n, m));
            return Some(AgentPart {
                optimum: x,
                ..AgentPart::of(r, 0, None)
            });
        }
        let counts = only(c.size, s, range.len());
        let mut received = (0..arrays(r.optimum.is_some())).map(|_| {
            let mut a = Vec::with_capacity(range.len() * m);
            for _ in 0..m {
                a.extend(c.group.gather_f64(c.rank, &[], &counts).unwrap_or_default());
            }
            Cow::Owned(a)
        });
        let (demand, average, gradient) = (received.next()?, received.next()?, received.next()?);
        Some(AgentPart {
            first: range.start,
            rows: range.len(),
            demand,
            average,
            gradient,
            optimum: received.next(),
        })
    }
}

/// The traces of every traced agent on rank 0, one at a time ([`Cluster::trace_parts`]).
pub(crate) struct TraceParts<'a> {
    cluster: &'a Cluster,
    r: &'a RunResult,
    layout: &'a ShardLayout,
    /// The next of `layout.traced`.
    next: usize,
}

impl<'a> Iterator for TraceParts<'a> {
    type Item = Cow<'a, Trace>;

    fn next(&mut self) -> Option<Cow<'a, Trace>> {
        let &(agent, owner) = self.layout.traced.get(self.next)?;
        self.next += 1;
        let (r, c) = (self.r, self.cluster);
        if owner == 0 {
            return r.traces.iter().find(|t| t.agent == agent).map(Cow::Borrowed);
        }
        let len = (r.steps as usize + 1) * r.resources.len();
        let all = c.group.gather_f64(c.rank, &[], &only(c.size, owner, 3 * len))?;
        Some(Cow::Owned(Trace {
            agent,
            demand: all[..len].to_vec(),
            average: all[len..2 * len].to_vec(),
            gradient: all[2 * len..].to_vec(),
        }))
    }
}
