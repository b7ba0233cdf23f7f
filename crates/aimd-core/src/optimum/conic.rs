//! The optimum as a conic program, solved by clarabel (docs/model.md section 6).
//!
//! clarabel solves `min 0.5 v^T P v + q^T v` subject to `A v + s = b`, `s` in a product of
//! cones. The variables `v` are `x` (column-major, `x_ij` at `j*n + i`) followed by one
//! epigraph variable `t_k` per power term that is neither linear nor quadratic. The rows:
//!
//! - `m` capacity equalities `sum_i x_ij = C_j` (zero cone);
//! - `n*m` rows `s = x >= 0` (non-negative cone);
//! - per epigraph term `c x_ij^p`: `s = (t_k, 1, x_ij)` in the 3-d power cone with
//!   exponent `1/p`, i.e. `t_k^(1/p) * 1^(1 - 1/p) >= |x_ij|`, so `t_k >= x_ij^p`, and
//!   `c t_k` enters the linear objective.
//!
//! Linear terms go into `q`, quadratic terms `c x^2` onto the diagonal of `P` as `2c`, and
//! the coupled family's `Q_i` blocks into `P` (upper triangle, as clarabel expects). The
//! matrices are assembled column by column in compressed sparse column form.
//!
//! clarabel's KKT conditions read `P v + q + A^T z = 0`, so an active agent has
//! `f_ij'(x*) = -z_j` for the dual `z_j` of capacity row `j`: the price is `mu_j = -z_j`.

use super::SolveOptions;
use crate::cost::{CoupledQuadratic, SeparablePolynomial};
use crate::error::{AimdError, Result};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT, SupportedConeT::*,
};

/// What clarabel returned, in the engine's terms.
#[derive(Debug, Clone)]
pub(crate) struct ConicSolution {
    pub x: Vec<f64>,
    pub prices: Vec<f64>,
    pub iterations: u64,
    pub warning: Option<String>,
}

/// The assembled program.
struct Program {
    p: CscMatrix<f64>,
    q: Vec<f64>,
    a: CscMatrix<f64>,
    b: Vec<f64>,
    cones: Vec<SupportedConeT<f64>>,
}

/// Column-by-column CSC assembly; rows within a column must be pushed in increasing order.
struct CscBuilder {
    rows: usize,
    colptr: Vec<usize>,
    rowval: Vec<usize>,
    nzval: Vec<f64>,
}

impl CscBuilder {
    fn new(rows: usize, cols: usize, nnz: usize) -> Self {
        let mut colptr = Vec::with_capacity(cols + 1);
        colptr.push(0);
        Self {
            rows,
            colptr,
            rowval: Vec::with_capacity(nnz),
            nzval: Vec::with_capacity(nnz),
        }
    }

    fn push(&mut self, row: usize, value: f64) {
        debug_assert!(row < self.rows);
        debug_assert!(self.rowval.len() == *self.colptr.last().unwrap() || *self.rowval.last().unwrap() < row);
        self.rowval.push(row);
        self.nzval.push(value);
    }

    fn end_column(&mut self) {
        self.colptr.push(self.rowval.len());
    }

    fn build(self) -> CscMatrix<f64> {
        let cols = self.colptr.len() - 1;
        CscMatrix::new(self.rows, cols, self.colptr, self.rowval, self.nzval)
    }
}

/// The conic form of separable polynomial costs.
fn separable_program(costs: &SeparablePolynomial, capacities: &[f64]) -> Program {
    let (n, m) = (costs.n_agents(), costs.n_resources());
    let nx = n * m;
    // Epigraph terms, ordered by x variable: (variable, coef, power).
    let mut epi: Vec<(usize, f64, f64)> = Vec::new();
    let mut q = vec![0.0; nx];
    let mut diag = vec![0.0; nx];
    for j in 0..m {
        for i in 0..n {
            let v = j * n + i;
            for (c, p) in costs.piece_terms(i, j) {
                if p == 1.0 {
                    q[v] += c;
                } else if p == 2.0 {
                    diag[v] += 2.0 * c;
                } else {
                    epi.push((v, c, p));
                }
            }
        }
    }
    let ne = epi.len();
    let nvar = nx + ne;
    q.extend(epi.iter().map(|&(_, c, _)| c));

    let mut p = CscBuilder::new(nvar, nvar, nx);
    for &d in &diag {
        if d != 0.0 {
            let v = p.colptr.len() - 1;
            p.push(v, d);
        }
        p.end_column();
    }
    for _ in 0..ne {
        p.end_column();
    }

    let cone0 = m + nx; // first power-cone row
    let nrows = cone0 + 3 * ne;
    let mut a = CscBuilder::new(nrows, nvar, 2 * nx + 2 * ne);
    let mut k = 0; // next epigraph term
    for v in 0..nx {
        a.push(v / n, 1.0); // capacity row of resource j = v / n
        a.push(m + v, -1.0); // s = x >= 0
        while k < ne && epi[k].0 == v {
            a.push(cone0 + 3 * k + 2, -1.0); // third cone entry: x
            k += 1;
        }
        a.end_column();
    }
    for k in 0..ne {
        a.push(cone0 + 3 * k, -1.0); // first cone entry: t
        a.end_column();
    }

    let mut b = vec![0.0; nrows];
    b[..m].copy_from_slice(capacities);
    for k in 0..ne {
        b[cone0 + 3 * k + 1] = 1.0; // second cone entry: the constant 1
    }
    let mut cones = Vec::with_capacity(2 + ne);
    cones.push(ZeroConeT(m));
    cones.push(NonnegativeConeT(nx));
    cones.extend(epi.iter().map(|&(_, _, p)| PowerConeT(1.0 / p)));
    Program {
        p: p.build(),
        q,
        a: a.build(),
        b,
        cones,
    }
}

/// The conic form of coupled quadratic costs.
fn quadratic_program(costs: &CoupledQuadratic, capacities: &[f64]) -> Program {
    let (n, m) = (costs.n_agents(), costs.n_resources());
    let nx = n * m;
    let mut q = vec![0.0; nx];
    let mut p = CscBuilder::new(nx, nx, n * m * (m + 1) / 2);
    for j in 0..m {
        for i in 0..n {
            q[j * n + i] = costs.q_linear(i, j);
            let qi = costs.q_matrix(i);
            // Column x_ij, rows x_ik for k <= j (upper triangle), increasing with k.
            for k in 0..=j {
                let val = qi[k * m + j];
                if val != 0.0 {
                    p.push(k * n + i, val);
                }
            }
            p.end_column();
        }
    }
    let mut a = CscBuilder::new(m + nx, nx, 2 * nx);
    for v in 0..nx {
        a.push(v / n, 1.0);
        a.push(m + v, -1.0);
        a.end_column();
    }
    let mut b = vec![0.0; m + nx];
    b[..m].copy_from_slice(capacities);
    Program {
        p: p.build(),
        q,
        a: a.build(),
        b,
        cones: vec![ZeroConeT(m), NonnegativeConeT(nx)],
    }
}

fn solver_error(status: impl Into<String>, detail: impl Into<String>) -> AimdError {
    AimdError::Solver {
        method: "clarabel",
        status: status.into(),
        detail: detail.into(),
    }
}

/// Why a status other than `Solved`/`AlmostSolved` leaves no usable optimum.
fn status_meaning(status: SolverStatus) -> &'static str {
    use SolverStatus::*;
    match status {
        PrimalInfeasible | AlmostPrimalInfeasible => {
            "clarabel found the capacity equalities with x >= 0 infeasible, which cannot be true for \
             positive capacities: the problem is numerically ill-posed (check the scale of the costs)"
        }
        DualInfeasible | AlmostDualInfeasible => {
            "clarabel found the objective unbounded below, which cannot be true for convex costs \
             increasing in every resource: check the costs"
        }
        MaxIterations => {
            "clarabel hit its iteration limit before converging, so its point is not the optimum \
             (raise SolveOptions.max_iter, or rescale costs with very large or small coefficients)"
        }
        MaxTime => "clarabel hit its time limit before converging, so its point is not the optimum",
        NumericalError | InsufficientProgress => {
            "clarabel ran into numerical trouble and stopped without an optimum (costs with very \
             large or very small coefficients, or very high powers, are the usual cause; rescale \
             them, or use the separable method for separable costs)"
        }
        _ => "clarabel did not produce an optimum",
    }
}

fn run(prog: Program, options: &SolveOptions, nx: usize, m: usize) -> Result<ConicSolution> {
    let tol = options.tolerance;
    let settings = DefaultSettingsBuilder::default()
        .verbose(options.verbose)
        .max_iter(options.max_iter)
        .tol_gap_abs(tol)
        .tol_gap_rel(tol)
        .tol_feas(tol)
        .build()
        .map_err(|e| solver_error("BadSettings", format!("invalid clarabel settings: {e}")))?;
    let mut solver = DefaultSolver::new(&prog.p, &prog.q, &prog.a, &prog.b, &prog.cones, settings)
        .map_err(|e| solver_error("BadInputData", format!("clarabel rejected the conic program: {e}")))?;
    solver.solve();
    let sol = &solver.solution;
    let warning = match sol.status {
        SolverStatus::Solved => None,
        SolverStatus::AlmostSolved => Some(format!(
            "clarabel stopped at reduced accuracy (AlmostSolved) after {} iterations: primal residual \
             {:.3e}, dual residual {:.3e}, objective {:.12e} (dual {:.12e}); distances to x* below \
             about the residuals are not meaningful",
            sol.iterations, sol.r_prim, sol.r_dual, sol.obj_val, sol.obj_val_dual
        )),
        status => {
            return Err(solver_error(
                format!("{status:?}"),
                format!(
                    "{} (after {} iterations, primal residual {:.3e}, dual residual {:.3e})",
                    status_meaning(status),
                    sol.iterations,
                    sol.r_prim,
                    sol.r_dual
                ),
            ));
        }
    };
    if let Some(v) = sol.x[..nx].iter().chain(&sol.z[..m]).find(|v| !v.is_finite()) {
        return Err(solver_error(
            format!("{:?}", sol.status),
            format!("clarabel returned a non-finite value ({v}) in its solution"),
        ));
    }
    // An interior point is >= 0 up to the residual; clip the rounding below 0.
    let x = sol.x[..nx].iter().map(|&v| v.max(0.0)).collect();
    let prices = sol.z[..m].iter().map(|&z| -z).collect();
    Ok(ConicSolution {
        x,
        prices,
        iterations: u64::from(sol.iterations),
        warning,
    })
}

/// Solves separable polynomial costs with clarabel.
pub(crate) fn solve_separable(
    costs: &SeparablePolynomial,
    capacities: &[f64],
    options: &SolveOptions,
) -> Result<ConicSolution> {
    let prog = separable_program(costs, capacities);
    run(
        prog,
        options,
        costs.n_agents() * costs.n_resources(),
        costs.n_resources(),
    )
}

/// Solves coupled quadratic costs with clarabel.
pub(crate) fn solve_quadratic(
    costs: &CoupledQuadratic,
    capacities: &[f64],
    options: &SolveOptions,
) -> Result<ConicSolution> {
    let prog = quadratic_program(costs, capacities);
    run(
        prog,
        options,
        costs.n_agents() * costs.n_resources(),
        costs.n_resources(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cost::Term;

    #[test]
    fn assembles_the_documented_layout() {
        // Agent 0: x + 2 x^2 + x^3 on resource 0; agent 1: x^2.5.
        let t = |agent, coef, power| Term {
            agent,
            resource: 0,
            coef,
            power,
        };
        let f =
            SeparablePolynomial::from_terms(2, 1, &[t(0, 1.0, 1.0), t(0, 2.0, 2.0), t(0, 1.0, 3.0), t(1, 1.0, 2.5)])
                .unwrap();
        let prog = separable_program(&f, &[3.0]);
        assert_eq!(prog.q, vec![1.0, 0.0, 1.0, 1.0]);
        assert_eq!(prog.p.colptr, vec![0, 1, 1, 1, 1]);
        assert_eq!((prog.p.rowval.clone(), prog.p.nzval.clone()), (vec![0], vec![4.0]));
        // rows: 0 capacity, 1..3 x >= 0, 3..6 cone of x_0^3, 6..9 cone of x_1^2.5
        assert_eq!(prog.a.colptr, vec![0, 3, 6, 7, 8]);
        assert_eq!(prog.a.rowval, vec![0, 1, 5, 0, 2, 8, 3, 6]);
        assert_eq!(prog.b, vec![3.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0]);
        assert!(prog.a.check_format().is_ok() && prog.p.check_format().is_ok());
        assert!(matches!(prog.cones[2], PowerConeT(a) if (a - 1.0 / 3.0).abs() < 1e-15));
        assert!(matches!(prog.cones[3], PowerConeT(a) if a == 0.4));
    }

    #[test]
    fn quadratic_blocks_are_upper_triangular() {
        let f = CoupledQuadratic::new(1, 2, vec![2.0, 1.0, 1.0, 3.0], vec![0.5, 0.0]).unwrap();
        let prog = quadratic_program(&f, &[1.0, 1.0]);
        assert_eq!(prog.p.colptr, vec![0, 1, 3]);
        assert_eq!(prog.p.rowval, vec![0, 0, 1]);
        assert_eq!(prog.p.nzval, vec![2.0, 1.0, 3.0]);
        assert!(prog.p.check_format().is_ok());
    }
}
