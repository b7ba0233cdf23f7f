//! Coupled quadratic costs `f_i(x) = 0.5 x^T Q_i x + q_i^T x`: the non-separable family
//! that proves the engine does not rely on separability.

use super::{Cost, Gradient};
use crate::columns::{Columns, ColumnsMut};
use crate::error::{AimdError, Result};
use nalgebra::{DMatrix, DMatrixView};
use std::ops::Range;

/// Per-agent quadratics with symmetric positive definite `Q_i` (`m x m`) and `q_i >= 0`.
///
/// Off-diagonal entries of `Q_i` may be negative (substitute resources); where that makes
/// a gradient negative the engine's `lambda` is clamped to 0 and counted.
#[derive(Debug, Clone)]
pub struct CoupledQuadratic {
    n: usize,
    m: usize,
    /// `n` row-major `m x m` blocks.
    q_mat: Vec<f64>,
    /// Column-major `n x m`: `q_lin[j*n + i]`.
    q_lin: Vec<f64>,
}

impl CoupledQuadratic {
    /// Builds the family from `n` row-major `m x m` matrices (`q_mat.len() == n*m*m`) and
    /// `n` linear terms given agent by agent (`q_lin.len() == n*m`, `q_lin[i*m + j]`).
    ///
    /// ```
    /// # use aimd_core::CoupledQuadratic;
    /// // One agent, two resources, Q = [[2, 1], [1, 2]], q = [0, 1].
    /// let f = CoupledQuadratic::new(1, 2, vec![2.0, 1.0, 1.0, 2.0], vec![0.0, 1.0])?;
    /// assert_eq!(f.n_agents(), 1);
    /// // Not positive definite:
    /// assert!(CoupledQuadratic::new(1, 2, vec![1.0, 2.0, 2.0, 1.0], vec![0.0, 0.0]).is_err());
    /// # Ok::<(), aimd_core::AimdError>(())
    /// ```
    pub fn new(n: usize, m: usize, q_mat: Vec<f64>, q_lin: Vec<f64>) -> Result<Self> {
        const CTX: &str = "coupled quadratic costs";
        if n == 0 || m == 0 {
            return Err(AimdError::input(
                CTX,
                format!("need n >= 1 and m >= 1, got n = {n}, m = {m}"),
            ));
        }
        if q_mat.len() != n * m * m {
            return Err(AimdError::input(
                CTX,
                format!("Q has {} values, expected n*m*m = {}", q_mat.len(), n * m * m),
            ));
        }
        if q_lin.len() != n * m {
            return Err(AimdError::input(
                CTX,
                format!("q has {} values, expected n*m = {}", q_lin.len(), n * m),
            ));
        }
        for i in 0..n {
            let block = &q_mat[i * m * m..(i + 1) * m * m];
            for (k, &v) in block.iter().enumerate() {
                if !v.is_finite() {
                    return Err(AimdError::parameter(
                        format!("Q[{i}][{}][{}]", k / m, k % m),
                        v,
                        "a finite number",
                    ));
                }
            }
            let qm = DMatrixView::from_slice(block, m, m);
            let asym = (qm - qm.transpose()).amax();
            if asym > 1e-12 * qm.amax().max(1.0) {
                return Err(AimdError::input(
                    CTX,
                    format!("Q[{i}] is not symmetric (max |Q - Q^T| = {asym:e})"),
                ));
            }
            if DMatrix::from(qm).cholesky().is_none() {
                return Err(AimdError::input(
                    CTX,
                    format!("Q[{i}] is not positive definite: the cost must be strictly convex"),
                ));
            }
            for j in 0..m {
                let v = q_lin[i * m + j];
                if !(v.is_finite() && v >= 0.0) {
                    return Err(AimdError::parameter(format!("q[{i}][{j}]"), v, "a finite number >= 0"));
                }
            }
        }
        let mut lin = vec![0.0; n * m];
        for i in 0..n {
            for j in 0..m {
                lin[j * n + i] = q_lin[i * m + j];
            }
        }
        Ok(Self {
            n,
            m,
            q_mat,
            q_lin: lin,
        })
    }

    /// Number of agents.
    pub fn n_agents(&self) -> usize {
        self.n
    }

    /// Number of resources.
    pub fn n_resources(&self) -> usize {
        self.m
    }

    /// The costs of the given agents only, renumbered `0..agents.len()` in the order given.
    pub fn subset(&self, agents: &[usize]) -> Result<Self> {
        let (n, m) = (self.n, self.m);
        let mut q = Vec::with_capacity(agents.len() * m * m);
        let mut lin = Vec::with_capacity(agents.len() * m);
        for &i in agents {
            if i >= n {
                return Err(AimdError::parameter("agents", i, format!("an agent index in 0..{n}")));
            }
            q.extend_from_slice(self.q_matrix(i));
            lin.extend((0..m).map(|j| self.q_linear(i, j)));
        }
        Self::new(agents.len(), m, q, lin)
    }

    /// Agent `i`'s `Q_i`, row-major `m x m`.
    pub fn q_matrix(&self, i: usize) -> &[f64] {
        &self.q_mat[i * self.m * self.m..(i + 1) * self.m * self.m]
    }

    /// Agent `i`'s linear coefficient for resource `j`.
    pub fn q_linear(&self, i: usize, j: usize) -> f64 {
        self.q_lin[j * self.n + i]
    }

    fn grad_one(&self, i: usize, r: usize, x: &Columns<'_>, j: usize) -> f64 {
        let q = self.q_matrix(i);
        let mut g = self.q_linear(i, j);
        for k in 0..self.m {
            g += q[j * self.m + k] * x.get(r, k);
        }
        g
    }
}

impl Cost for CoupledQuadratic {
    fn cost_block(&self, agents: Range<usize>, x: Columns<'_>, out: &mut [f64]) -> Result<()> {
        for (r, i) in agents.enumerate() {
            let q = self.q_matrix(i);
            let mut c = 0.0;
            for j in 0..self.m {
                let xj = x.get(r, j);
                let mut qx = 0.0;
                for k in 0..self.m {
                    qx += q[j * self.m + k] * x.get(r, k);
                }
                c += 0.5 * xj * qx + self.q_linear(i, j) * xj;
            }
            out[r] = c;
        }
        Ok(())
    }
}

impl Gradient for CoupledQuadratic {
    fn gradient_block(&self, agents: Range<usize>, x: Columns<'_>, mut out: ColumnsMut<'_>) -> Result<()> {
        for (r, i) in agents.enumerate() {
            for j in 0..self.m {
                out.set(r, j, self.grad_one(i, r, &x, j));
            }
        }
        Ok(())
    }

    fn gradient_ratio_at_zero(&self, agent: usize, resource: usize, x: Columns<'_>) -> Option<f64> {
        // g_j(x) / x_j with x_j -> 0+: finite only when g_j vanishes there, then -> Q_jj.
        let q = self.q_matrix(agent);
        let m = self.m;
        let mut g0 = self.q_linear(agent, resource);
        for k in 0..m {
            if k != resource {
                g0 += q[resource * m + k] * x.get(0, k);
            }
        }
        (g0 == 0.0).then_some(q[resource * m + resource])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cost_and_gradient() {
        // Two agents, Q_0 = [[2,1],[1,2]], q_0 = (0,1); Q_1 = [[1,0],[0,3]], q_1 = (1,0).
        let f = CoupledQuadratic::new(
            2,
            2,
            vec![2.0, 1.0, 1.0, 2.0, 1.0, 0.0, 0.0, 3.0],
            vec![0.0, 1.0, 1.0, 0.0],
        )
        .unwrap();
        let x = [1.0, 2.0, 3.0, 1.0]; // agent 0 = (1, 3), agent 1 = (2, 1)
        let mut c = [0.0; 2];
        f.cost_block(0..2, Columns::new(&x, 2), &mut c).unwrap();
        assert_eq!(c[0], 0.5 * (2.0 + 2.0 * 3.0 + 2.0 * 9.0) + 3.0);
        assert_eq!(c[1], 0.5 * (4.0 + 3.0) + 2.0);
        let mut g = [0.0; 4];
        f.gradient_block(0..2, Columns::new(&x, 2), ColumnsMut::new(&mut g, 2))
            .unwrap();
        assert_eq!(g, [5.0, 3.0, 8.0, 3.0]);
    }

    #[test]
    fn validates() {
        let e = CoupledQuadratic::new(1, 2, vec![2.0, 1.0, 0.0, 2.0], vec![0.0, 0.0]).unwrap_err();
        assert!(e.to_string().contains("not symmetric"), "{e}");
        let e = CoupledQuadratic::new(1, 1, vec![1.0], vec![-1.0]).unwrap_err();
        assert!(e.to_string().contains("q[0][0] = -1"), "{e}");
        let e = CoupledQuadratic::new(1, 1, vec![0.0], vec![1.0]).unwrap_err();
        assert!(e.to_string().contains("positive definite"), "{e}");
        let e = CoupledQuadratic::new(2, 1, vec![1.0], vec![1.0, 1.0]).unwrap_err();
        assert!(e.to_string().contains("expected n*m*m = 2"), "{e}");
    }
}
