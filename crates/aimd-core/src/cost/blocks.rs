//! A cost over many agents at once, evaluated in fixed blocks of agents (so every caller,
//! and every shard, groups the same agents the same way): the social cost, exactly summed,
//! and the gradient matrix. The engine, the optimum's certificate and the metrics use them.

use super::{Cost, CostModel, Gradient};
use crate::columns::{Columns, ColumnsMut};
use crate::error::Result;
use crate::exact::ExactSum;
use rayon::prelude::*;
use std::ops::Range;

/// `sum_i f_i(x_i)` over the global agents `agents` (`x` is theirs, `n x m`), from fixed
/// blocks combined exactly.
pub(crate) fn social_cost(cost: &CostModel, x: &[f64], agents: Range<usize>, block: usize) -> Result<f64> {
    Ok(social_cost_exact(cost, x, agents, block)?.value())
}

/// [`social_cost`] before its one rounding: the exact sum of the blocks' costs, to be
/// combined with other shards' (blocks start at `agents.start`).
pub(crate) fn social_cost_exact(cost: &CostModel, x: &[f64], agents: Range<usize>, block: usize) -> Result<ExactSum> {
    let n = agents.len();
    let blocks = n.div_ceil(block);
    let one = |b: usize| -> Result<f64> {
        let lo = b * block;
        let hi = (lo + block).min(n);
        let mut c = vec![0.0; hi - lo];
        let g = agents.start + lo..agents.start + hi;
        cost.cost_block(g, Columns::new(x, n).block(lo..hi), &mut c)?;
        Ok(c.iter().sum())
    };
    let parts: Vec<f64> = if cost.is_thread_safe() && blocks > 1 {
        (0..blocks).into_par_iter().map(one).collect::<Result<_>>()?
    } else {
        (0..blocks).map(one).collect::<Result<_>>()?
    };
    let mut s = ExactSum::new();
    s.add_all(&parts);
    Ok(s)
}

/// Gradients of the global agents `agents` at `x` (theirs, `n x m`), column-major.
pub(crate) fn gradient_matrix(cost: &CostModel, x: &[f64], agents: Range<usize>, block: usize) -> Result<Vec<f64>> {
    let m = cost.n_resources();
    let n = agents.len();
    let mut out = vec![0.0; n * m];
    let mut buf = vec![0.0; block.min(n) * m];
    let mut lo = 0;
    while lo < n {
        let hi = (lo + block).min(n);
        let rows = hi - lo;
        let b = &mut buf[..rows * m];
        let g = agents.start + lo..agents.start + hi;
        cost.gradient_block(g, Columns::new(x, n).block(lo..hi), ColumnsMut::new(b, rows))?;
        for j in 0..m {
            out[j * n + lo..j * n + hi].copy_from_slice(&b[j * rows..(j + 1) * rows]);
        }
        lo = hi;
    }
    Ok(out)
}
