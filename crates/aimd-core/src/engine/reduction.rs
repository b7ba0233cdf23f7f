//! The reduction stage of a step ([`StepReduction`]): the chunks' partial sums in, the totals
//! the control unit observes next out, added exactly ([`ExactSum`]) and, for a sharded
//! engine, combined with the other shards' ([`Combine`]).

use crate::engine::kernel::{ChunkOut, lane_sum};
use crate::error::AimdError;
use crate::exact::{CHUNK_AGENTS, Combine, ExactSum, LIMBS, exact_sum_of_one};
use std::sync::Arc;

/// Most steps one block advances ([`Engine::step_block`](crate::Engine::step_block)): enough to read the state once
/// for several steps, few enough that the per-step partials stay small (`MAX_BLOCK x m`
/// per chunk of agents).
pub const MAX_BLOCK_STEPS: usize = 8;

/// The reduction stage of an engine's step: the partial sums of its chunks in, the totals
/// the control unit observes next out, combined exactly, and with the other shards'
/// through the [`Combine`] of a sharded engine.
pub(crate) struct StepReduction {
    m: usize,
    /// Chunks per resource column.
    chunks: usize,
    /// Combines the partials with the other shards' (`None`: the engine runs every agent).
    group: Option<Arc<dyn Combine>>,
    /// What each chunk of the column being updated reported.
    partials: Vec<ChunkOut>,
    /// What each column reported, when every column is one chunk and a step moves them
    /// all in one call (`[j]`; empty otherwise).
    columns: Vec<ChunkOut>,
    /// What each chunk reported at each step of a block ([`block_partials_mut`]), as
    /// `[(j * chunks + c) * block + i]`: sized once, for blocks of up to `block` steps.
    ///
    /// [`block_partials_mut`]: Self::block_partials_mut
    block_partials: Vec<ChunkOut>,
    block: usize,
    /// A sharded block's integers, step after step (the `buf` of each step's
    /// [`combine`](Self::combine)), summed over the shards in one call for the whole block.
    block_buf: Vec<i64>,
    /// This step's demand sum of every chunk, `[j * chunks + c]`: the partials the exact
    /// reduction combines into the totals.
    chunk_sums: Vec<f64>,
    sums: Vec<ExactSum>,
    /// This step's clamped evaluations and lost bits per resource (before combining).
    step_clamped: Vec<u64>,
    step_lost: Vec<u64>,
    /// The integer buffer a sharded step combines.
    buf: Vec<i64>,
    /// A stop asked for here, and whether any shard has asked.
    stop_requested: bool,
    stop_agreed: bool,
}

impl StepReduction {
    /// The reduction of an engine of `n` agents and `m` resources.
    pub fn new(n: usize, m: usize, group: Option<Arc<dyn Combine>>) -> Self {
        let chunks = n.div_ceil(CHUNK_AGENTS);
        Self {
            m,
            chunks,
            group,
            partials: vec![ChunkOut::default(); chunks],
            columns: vec![ChunkOut::default(); if chunks == 1 { m } else { 0 }],
            block_partials: Vec::new(),
            block: 0,
            block_buf: Vec::new(),
            chunk_sums: vec![0.0; m * chunks],
            sums: vec![ExactSum::new(); m],
            step_clamped: vec![0; m],
            step_lost: vec![0; m],
            buf: Vec::new(),
            stop_requested: false,
            stop_agreed: false,
        }
    }

    /// Where the chunks of one column report.
    pub fn partials_mut(&mut self) -> &mut [ChunkOut] {
        &mut self.partials
    }

    /// Where the columns of a step of one chunk each report, column `j` at `[j]`.
    pub fn columns_mut(&mut self) -> &mut [ChunkOut] {
        &mut self.columns
    }

    /// [`collect`](Self::collect) of every column of a step whose columns are one chunk
    /// each ([`columns_mut`](Self::columns_mut)), in column order: the first column that
    /// found a non-finite value is the step's error (the columns after it never ran).
    pub fn collect_columns(&mut self, next: u64, offset: usize) -> crate::Result<()> {
        debug_assert_eq!((self.chunks, self.columns.len()), (1, self.m));
        for (j, p) in self.columns.iter().enumerate() {
            Self::take(
                &mut self.chunk_sums,
                &mut self.step_clamped,
                &mut self.step_lost,
                1,
                std::iter::once(p),
                j,
                next,
                offset,
            )?;
        }
        Ok(())
    }

    /// Room for the partials of blocks of up to `steps` steps (allocated here, once).
    pub fn reserve_block(&mut self, steps: usize) {
        self.block = steps;
        self.block_partials = vec![ChunkOut::default(); self.m * self.chunks * steps];
        if self.group.is_some() {
            self.block_buf = vec![0; steps * self.step_ints()];
        }
    }

    /// The integers one sharded step combines: `m` exact sums, the clamped and lost counts
    /// per resource, the stop and the failure flags.
    fn step_ints(&self) -> usize {
        self.m * LIMBS + 2 * self.m + 2
    }

    /// Stages step `i` of a sharded block: what [`combine`](Self::combine) would send for
    /// the partials just collected (`ok`: collected without error; else the failure flag).
    pub fn stage(&mut self, i: usize, ok: bool) {
        let per = self.step_ints();
        let mut buf = std::mem::take(&mut self.block_buf);
        self.encode(ok, &mut buf[i * per..(i + 1) * per]);
        self.block_buf = buf;
    }

    /// The integers a sharded step sends ([`step_ints`](Self::step_ints) of them) into
    /// `buf`: each resource's exact sum of the collected partials (none when `ok` is false),
    /// the clamped and lost counts, the stop request and the failure flag.
    fn encode(&mut self, ok: bool, buf: &mut [i64]) {
        let (m, chunks, per) = (self.m, self.chunks, self.step_ints());
        for j in 0..m {
            let s = &mut self.sums[j];
            s.clear();
            if ok {
                s.add_all(&self.chunk_sums[j * chunks..(j + 1) * chunks]);
            }
            buf[j * LIMBS..(j + 1) * LIMBS].copy_from_slice(s.limbs());
        }
        for j in 0..m {
            buf[m * LIMBS + j] = self.step_clamped[j] as i64;
            buf[m * LIMBS + m + j] = self.step_lost[j] as i64;
        }
        buf[per - 2] = i64::from(self.stop_requested);
        buf[per - 1] = i64::from(!ok);
    }

    /// Reads one step's integers summed over the shards (as [`encode`](Self::encode) laid
    /// them out): whether the shards agreed to stop, whether any failed, and else the totals
    /// the control unit observes next and the counts.
    fn decode(
        &mut self,
        buf: &[i64],
        local: crate::Result<()>,
        step: u64,
        totals: &mut [f64],
        clamped: &mut [u64],
        lost: &mut [u64],
    ) -> crate::Result<()> {
        let (m, per) = (self.m, self.step_ints());
        self.stop_agreed = buf[per - 2] > 0;
        if buf[per - 1] > 0 {
            local?;
            return Err(AimdError::input(
                "shard",
                format!("another shard failed at step {step}; its error ends the run"),
            ));
        }
        for j in 0..m {
            let limbs: &[i64; LIMBS] = buf[j * LIMBS..(j + 1) * LIMBS].try_into().expect("LIMBS per resource");
            totals[j] = ExactSum::from_limbs(limbs).value();
            clamped[j] += buf[m * LIMBS + j] as u64;
            lost[j] += buf[m * LIMBS + m + j] as u64;
        }
        Ok(())
    }

    /// Sums the first `b` staged steps over the shards: one [`Combine::sum_i64`] for the
    /// block instead of one per step (integer sums, so the same totals).
    pub fn combine_staged(&mut self, b: usize) {
        let per = self.step_ints();
        let group = self.group.clone().expect("a sharded engine stages its blocks");
        group.sum_i64(&mut self.block_buf[..b * per]);
    }

    /// Finishes step `i` of a combined block as [`combine`](Self::combine) finishes a step:
    /// the totals the control unit observes next, the counts, whether the shards agreed to
    /// stop and whether any failed.
    pub fn finish_staged(
        &mut self,
        i: usize,
        local: crate::Result<()>,
        step: u64,
        totals: &mut [f64],
        clamped: &mut [u64],
        lost: &mut [u64],
    ) -> crate::Result<()> {
        let per = self.step_ints();
        let buf = std::mem::take(&mut self.block_buf);
        let r = self.decode(&buf[i * per..(i + 1) * per], local, step, totals, clamped, lost);
        self.block_buf = buf;
        r
    }

    /// Where the chunks of resource `j`'s column report in a block: `block` entries per
    /// chunk (the steps of the block in order), chunk after chunk.
    pub fn block_partials_mut(&mut self, j: usize) -> &mut [ChunkOut] {
        let per_column = self.chunks * self.block;
        &mut self.block_partials[j * per_column..(j + 1) * per_column]
    }

    /// [`collect`](Self::collect) for step `i` of a block: the partials of resource `j`'s
    /// column in the step to `next`, as the chunks reported them there.
    pub fn collect_block(&mut self, j: usize, i: usize, next: u64, offset: usize) -> crate::Result<()> {
        let (chunks, block) = (self.chunks, self.block);
        debug_assert!(i < block);
        let column = &self.block_partials[j * chunks * block..(j + 1) * chunks * block];
        let parts = column.iter().skip(i).step_by(block.max(1));
        Self::take(
            &mut self.chunk_sums,
            &mut self.step_clamped,
            &mut self.step_lost,
            chunks,
            parts,
            j,
            next,
            offset,
        )
    }

    /// Takes in the partials of resource `j`'s column just updated in the step to `next`
    /// (the engine's agents start at global `offset`): the first non-finite value any chunk
    /// found is the step's error.
    pub fn collect(&mut self, j: usize, next: u64, offset: usize) -> crate::Result<()> {
        let chunks = self.chunks;
        Self::take(
            &mut self.chunk_sums,
            &mut self.step_clamped,
            &mut self.step_lost,
            chunks,
            self.partials.iter(),
            j,
            next,
            offset,
        )
    }

    /// The body of [`collect`](Self::collect): `parts` holds the column's chunks in order.
    #[allow(clippy::too_many_arguments)]
    fn take<'p>(
        chunk_sums: &mut [f64],
        step_clamped: &mut [u64],
        step_lost: &mut [u64],
        chunks: usize,
        parts: impl Iterator<Item = &'p ChunkOut>,
        j: usize,
        next: u64,
        offset: usize,
    ) -> crate::Result<()> {
        let (mut clamped, mut lost) = (0, 0);
        for (c, p) in parts.enumerate() {
            if let Some((off, quantity, value)) = p.bad {
                return Err(AimdError::NonFinite {
                    quantity,
                    value,
                    step: next,
                    agent: offset + c * CHUNK_AGENTS + off,
                    resource: j,
                });
            }
            chunk_sums[j * chunks + c] = p.sum_x;
            clamped += p.clamped;
            lost += p.lost;
        }
        step_clamped[j] = clamped;
        step_lost[j] = lost;
        Ok(())
    }

    /// Recomputes the chunk sums from the `n x m` column-major `demand` after joins and
    /// leaves changed it: the same chunk sums the kernels produce.
    pub fn resum(&mut self, demand: &[f64], n: usize) {
        for (s, x) in self
            .chunk_sums
            .iter_mut()
            .zip(demand.chunks(n.max(1)).flat_map(|col| col.chunks(CHUNK_AGENTS)))
        {
            *s = lane_sum(x);
        }
    }

    /// Combines the chunk partials of the step (`local`: how the shard-local part of step
    /// `step` went) into the `totals` the control unit observes next, and adds the step's
    /// counts to `clamped` and `lost`: exactly, so the totals do not depend on how agents
    /// are split into chunks, threads or shards. A sharded engine also learns here whether
    /// any shard failed or asked to stop.
    pub fn combine(
        &mut self,
        local: crate::Result<()>,
        step: u64,
        totals: &mut [f64],
        clamped: &mut [u64],
        lost: &mut [u64],
    ) -> crate::Result<()> {
        let m = self.m;
        if self.group.is_some() {
            return self.combine_shards(local, step, totals, clamped, lost);
        }
        local?;
        let (totals, clamped, lost) = (&mut totals[..m], &mut clamped[..m], &mut lost[..m]);
        let (step_clamped, step_lost) = (&self.step_clamped[..m], &self.step_lost[..m]);
        if self.chunks == 1 {
            // One chunk per column (at most CHUNK_AGENTS agents): the exact sum of one
            // value is that value, without the limbs.
            let sums = &self.chunk_sums[..m];
            for j in 0..m {
                totals[j] = exact_sum_of_one(sums[j]);
                clamped[j] += step_clamped[j];
                lost[j] += step_lost[j];
            }
            return Ok(());
        }
        let chunks = self.chunks;
        for j in 0..m {
            let s = &mut self.sums[j];
            s.clear();
            s.add_all(&self.chunk_sums[j * chunks..(j + 1) * chunks]);
            totals[j] = s.value();
            clamped[j] += step_clamped[j];
            lost[j] += step_lost[j];
        }
        Ok(())
    }

    /// [`combine`](Self::combine) of a shard: its integers summed with the other shards'.
    #[inline(never)]
    fn combine_shards(
        &mut self,
        local: crate::Result<()>,
        step: u64,
        totals: &mut [f64],
        clamped: &mut [u64],
        lost: &mut [u64],
    ) -> crate::Result<()> {
        let group = self.group.clone().expect("a shard combines through its group");
        let mut buf = std::mem::take(&mut self.buf);
        buf.resize(self.step_ints(), 0); // allocates on the first step only
        self.encode(local.is_ok(), &mut buf);
        group.sum_i64(&mut buf);
        let r = self.decode(&buf, local, step, totals, clamped, lost);
        self.buf = buf;
        r
    }

    /// Asks to stop: a shard passes the request on with its next step; an engine that is
    /// not sharded agrees at once.
    pub fn request_stop(&mut self) {
        self.stop_requested = true;
        if self.group.is_none() {
            self.stop_agreed = true;
        }
    }

    /// Whether a stop was requested here or, for a shard, by any shard by the last step.
    pub fn stop_agreed(&self) -> bool {
        self.stop_agreed
    }

    /// The group of a sharded engine.
    pub fn group(&self) -> Option<&dyn Combine> {
        self.group.as_deref()
    }
}
