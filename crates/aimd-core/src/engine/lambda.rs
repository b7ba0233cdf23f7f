//! The scaling factors of costs whose gradient couples resources: every gradient at
//! `xbar(k)` must be taken before any column moves on to `k + 1`, so they are computed for
//! all resources at the start of a step, in blocks of agents, and the chunks read them.
//! Separable costs need none of this: a chunk computes its own factors as it goes.

use crate::columns::{Columns, ColumnsMut};
use crate::control::SignalPath;
use crate::cost::{CostModel, Gradient};
use crate::engine::channel::ChannelState;
use crate::engine::kernel::{self, CHUNK};
use crate::engine::workers::Workers;
use crate::error::{AimdError, Result};
use crate::model::scenario::Scenario;
use rayon::prelude::*;

/// The precomputed scaling factors of the engine's agents.
#[derive(Debug, Clone)]
pub(crate) struct Lambdas {
    /// Raw scaling factors for costs that are not separable, in blocks of `block` agents,
    /// each block column-major (empty for separable costs).
    buf: Vec<f64>,
    /// Agents per block of the cost's gradient evaluations (also what the metrics use).
    block: usize,
    n: usize,
    m: usize,
    /// The resources whose events some agent may hear this step.
    heard: Vec<bool>,
}

/// Where the precomputed scaling factors of one resource are in [`Lambdas`].
#[derive(Clone, Copy)]
pub(crate) struct LambdaColumn<'a> {
    buf: &'a [f64],
    n: usize,
    m: usize,
    block: usize,
    j: usize,
}

impl<'a> LambdaColumn<'a> {
    /// The factors of local agents `lo..lo + len` (within one block).
    pub fn chunk(&self, lo: usize, len: usize) -> &'a [f64] {
        let b = lo / self.block;
        let start = b * self.block;
        let rows = self.block.min(self.n - start);
        let at = start * self.m + self.j * rows + (lo - start);
        &self.buf[at..at + len]
    }
}

impl Lambdas {
    /// The buffers for `n` agents and `m` resources under `cost`: a user-supplied gradient
    /// is called once per step for all agents, the others per chunk.
    pub fn new(cost: &CostModel, n: usize, m: usize) -> Self {
        let block = match cost {
            CostModel::Custom(_) => n.next_multiple_of(CHUNK),
            _ => CHUNK,
        };
        let buf = if cost.as_separable().is_some() {
            Vec::new()
        } else {
            vec![0.0; n * m]
        };
        Self {
            buf,
            block,
            n,
            m,
            heard: vec![false; m],
        }
    }

    /// Agents per block of gradient evaluations.
    pub fn block(&self) -> usize {
        self.block
    }

    /// Resource `j`'s precomputed factors (`None`: the cost is separable).
    pub fn column(&self, j: usize) -> Option<LambdaColumn<'_>> {
        (!self.buf.is_empty()).then_some(LambdaColumn {
            buf: &self.buf,
            n: self.n,
            m: self.m,
            block: self.block,
            j,
        })
    }

    /// Whether the factors are precomputed here (the cost is not separable).
    pub fn precomputed(&self) -> bool {
        !self.buf.is_empty()
    }

    /// Marks the resources whose events some agent may hear this step (all agents hear
    /// `acting` on a perfect channel; late agents hear older bits); returns whether any.
    pub fn hear(&mut self, acting: &[bool], channel: Option<&ChannelState>, signal: &SignalPath) -> bool {
        self.heard.copy_from_slice(acting);
        if let Some(ch) = channel {
            ch.add_late_bits(signal, &mut self.heard);
        }
        self.heard.iter().any(|&b| b)
    }

    /// The factors at `average` (`xbar(k)`, `k = step`) of the resources [`hear`](Self::hear)
    /// marked, for the engine's agents (global `offset..offset + n`).
    pub fn precompute(
        &mut self,
        scenario: &Scenario,
        average: &[f64],
        offset: usize,
        step: u64,
        workers: &Workers,
    ) -> Result<()> {
        let (n, m, block) = (self.n, self.m, self.block);
        let cost = scenario.agents().cost();
        let avg = Columns::new(average, n);
        let heard = &self.heard;
        let one = |b: usize, buf: &mut [f64]| -> Result<()> {
            let lo = b * block;
            let rows = buf.len() / m;
            let x = avg.block(lo..lo + rows);
            let g = offset + lo;
            cost.gradient_block(g..g + rows, x, ColumnsMut::new(buf, rows))?;
            if let Some(pos) = buf.iter().position(|g| !g.is_finite()) {
                return Err(AimdError::NonFinite {
                    quantity: "gradient",
                    value: buf[pos],
                    step: step + 1,
                    agent: g + pos % rows,
                    resource: pos / rows,
                });
            }
            for (j, r) in scenario.resources().iter().enumerate() {
                if heard[j] {
                    let col = &mut buf[j * rows..(j + 1) * rows];
                    kernel::scaling_factors(r.gamma_norm, x.column(j), col, |i| {
                        cost.gradient_ratio_at_zero(g + i, j, x.block(i..i + 1))
                    });
                }
            }
            Ok(())
        };
        let buf = &mut self.buf;
        if cost.is_thread_safe() && Workers::parallel(n) {
            let work = || {
                buf.par_chunks_mut(block * m)
                    .enumerate()
                    .try_for_each(|(b, c)| one(b, c))
            };
            workers.install(work)
        } else {
            buf.chunks_mut(block * m).enumerate().try_for_each(|(b, c)| one(b, c))
        }
    }
}
