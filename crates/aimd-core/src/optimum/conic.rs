//! The optimum as a conic program, solved by clarabel (docs/model.md section 6).
//!
//! clarabel solves `min 0.5 v^T P v + q^T v` subject to `A v + s = b`, `s` in a product of
//! cones. The variables `v` are the scaled demands `y` (column-major, `y_ij` at `j*n + i`)
//! followed by one epigraph variable `t_k` per power term that is neither linear nor
//! quadratic. The rows:
//!
//! - `m` capacity equalities `sum_i y_ij = n` (zero cone);
//! - `n*m` rows `s = y >= 0` (non-negative cone);
//! - per epigraph term `c y_ij^p`: `s = (t_k, 1, y_ij)` in the 3-d power cone with
//!   exponent `1/p`, i.e. `t_k^(1/p) * 1^(1 - 1/p) >= |y_ij|`, so `t_k >= y_ij^p`, and
//!   `c t_k` enters the linear objective.
//!
//! Linear terms go into `q`, quadratic terms `c y^2` onto the diagonal of `P` as `2c`, and
//! the coupled family's `Q_i` blocks into `P` (upper triangle, as clarabel expects). The
//! matrices are assembled column by column in compressed sparse column form.
//!
//! **Scaling.** An interior-point method has absolute tolerances and a regularisation of
//! fixed size, so it must see data of order one whatever the user's units (at capacity
//! `1e-6` the unscaled program gave prices 9x off without a warning). The program is
//! therefore written in `y_ij = x_ij / s_j` with `s_j = C_j / n` (every `y` is of order
//! one, the capacity rows read `sum_i y_ij = n`) and the objective divided by `K_j`, the
//! largest mean marginal cost of a strictly convex term at `y = 1` (linear terms only
//! price agents out; they set `K_j` only where nothing else exists), per resource for
//! separable costs, whose resources are independent problems; one `K` for coupled
//! quadratics, which mix them (their diagonal and linear terms).
//! Scales are computed in logarithms, so even capacities near the limits of `f64` give
//! finite coefficients where the answer is representable at all. clarabel's KKT
//! conditions read `P v + q + A^T z = 0`, so `dF/dy_ij = -K_j z_j` for an active agent and
//! the price is `mu_j = dF/dx_ij = -z_j K_j / s_j`.
//!
//! **Retries.** When clarabel stops short (`InsufficientProgress`, `AlmostSolved`,
//! `NumericalError`, `MaxIterations`), or its answer fails the certificate, it is run
//! again with other settings (stronger regularisation and iterative refinement, the
//! variables zoomed by 4 and by 1/4, no equilibration with shorter steps); every
//! iterate is judged by its KKT certificate in the user's units and the best one is
//! returned, so the caller can call it optimal, inaccurate, or fail.

use super::{Candidate, Judged, SolveOptions};
use crate::cost::{CoupledQuadratic, SeparablePolynomial};
use crate::error::{AimdError, Result};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT, SupportedConeT::*,
};

/// The assembled program and how to map its answer back to the user's units.
struct Program {
    p: CscMatrix<f64>,
    q: Vec<f64>,
    a: CscMatrix<f64>,
    b: Vec<f64>,
    cones: Vec<SupportedConeT<f64>>,
    /// `s_j = C_j / n`: `x_ij = s_j y_ij`.
    share: Vec<f64>,
    /// `ln(K_j / s_j)`: `mu_j = -z_j exp(price_log_scale[j])`.
    price_log_scale: Vec<f64>,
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

/// `ln(zoom * C_j / n)` per resource.
fn log_shares(capacities: &[f64], n: usize, zoom: f64) -> Vec<f64> {
    capacities
        .iter()
        .map(|&c| c.ln() - (n as f64).ln() + zoom.ln())
        .collect()
}

/// `ln(mean of v)`, `-inf` for an all-zero `v`.
fn ln_mean(v: impl Iterator<Item = f64>, n: usize) -> f64 {
    (v.sum::<f64>() / n as f64).ln()
}

/// `c exp(ln_factor)` computed as one exponential, so that a tiny factor and a huge `c`
/// (or the reverse) do not underflow or overflow on the way.
fn scaled(c: f64, ln_factor: f64) -> f64 {
    if c == 0.0 { 0.0 } else { (c.ln() + ln_factor).exp() }
}

/// The largest finite entry, or 0 when there is none (the scale is then left alone).
fn ln_max(v: impl Iterator<Item = f64>) -> f64 {
    let m = v.filter(|x| x.is_finite()).fold(f64::NEG_INFINITY, f64::max);
    if m.is_finite() { m } else { 0.0 }
}

/// The capacity, sign and cone rows shared by both families, with the capacity rows at
/// `sum_i y_ij = n / zoom`.
fn constraint_rows(n: usize, m: usize, nx: usize, cone_entries: &[usize], zoom: f64) -> (CscMatrix<f64>, Vec<f64>) {
    let ne = cone_entries.len();
    let nvar = nx + ne;
    let cone0 = m + nx; // first power-cone row
    let nrows = cone0 + 3 * ne;
    let mut a = CscBuilder::new(nrows, nvar, 2 * nx + 2 * ne);
    let mut k = 0; // next epigraph term
    for v in 0..nx {
        a.push(v / n, 1.0); // capacity row of resource j = v / n
        a.push(m + v, -1.0); // s = y >= 0
        while k < ne && cone_entries[k] == v {
            a.push(cone0 + 3 * k + 2, -1.0); // third cone entry: y
            k += 1;
        }
        a.end_column();
    }
    for k in 0..ne {
        a.push(cone0 + 3 * k, -1.0); // first cone entry: t
        a.end_column();
    }
    let mut b = vec![0.0; nrows];
    b[..m].fill(n as f64 / zoom);
    for k in 0..ne {
        b[cone0 + 3 * k + 1] = 1.0; // second cone entry: the constant 1
    }
    (a.build(), b)
}

/// The conic form of separable polynomial costs, scaled.
fn separable_program(costs: &SeparablePolynomial, capacities: &[f64], zoom: f64) -> Program {
    let (n, m) = (costs.n_agents(), costs.n_resources());
    let nx = n * m;
    let ln_s = log_shares(capacities, n, zoom);
    // ln K_j: the largest mean marginal cost of one power p > 1 at y = 1, `p c s_j^p`.
    let ln_k: Vec<f64> = (0..m)
        .map(|j| {
            // Strictly convex terms set the price; a large linear term only prices its
            // agents out, and scaling by it would flatten the curvature that matters.
            let powers = costs.powers(j);
            let curved = powers.iter().any(|&p| p > 1.0);
            ln_max(powers.into_iter().filter(|&p| p > 1.0 || !curved).map(|p| {
                let coef = costs.coefficients(j, p).expect("every listed power has coefficients");
                ln_mean(coef.iter(), n) + p.ln() + p * ln_s[j]
            }))
        })
        .collect();
    // Epigraph terms, ordered by variable: (variable, scaled coef, power).
    let mut epi: Vec<(usize, f64, f64)> = Vec::new();
    let mut q = vec![0.0; nx];
    let mut diag = vec![0.0; nx];
    for j in 0..m {
        for i in 0..n {
            let v = j * n + i;
            for (c, p) in costs.piece_terms(i, j) {
                let c = scaled(c, p * ln_s[j] - ln_k[j]);
                if c == 0.0 {
                    continue;
                }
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

    let mut pm = CscBuilder::new(nvar, nvar, nx);
    for (v, &d) in diag.iter().enumerate() {
        if d != 0.0 {
            pm.push(v, d);
        }
        pm.end_column();
    }
    for _ in 0..ne {
        pm.end_column();
    }
    let entries: Vec<usize> = epi.iter().map(|&(v, _, _)| v).collect();
    let (a, b) = constraint_rows(n, m, nx, &entries, zoom);
    let mut cones = Vec::with_capacity(2 + ne);
    cones.push(ZeroConeT(m));
    cones.push(NonnegativeConeT(nx));
    cones.extend(epi.iter().map(|&(_, _, p)| PowerConeT(1.0 / p)));
    Program {
        p: pm.build(),
        q,
        a,
        b,
        cones,
        share: ln_s.iter().map(|l| l.exp()).collect(),
        price_log_scale: (0..m).map(|j| ln_k[j] - ln_s[j]).collect(),
    }
}

/// The conic form of coupled quadratic costs, scaled.
fn quadratic_program(costs: &CoupledQuadratic, capacities: &[f64], zoom: f64) -> Program {
    let (n, m) = (costs.n_agents(), costs.n_resources());
    let nx = n * m;
    let ln_s = log_shares(capacities, n, zoom);
    // One ln K for the whole objective: the largest mean diagonal or linear marginal cost
    // at y = 1 (`Q_jj s_j^2` or `q_j s_j`).
    let ln_k = ln_max((0..m).flat_map(|j| {
        let diag = ln_mean((0..n).map(|i| costs.q_matrix(i)[j * m + j]), n) + 2.0 * ln_s[j];
        let lin = ln_mean((0..n).map(|i| costs.q_linear(i, j)), n) + ln_s[j];
        [diag, lin]
    }));
    let mut q = vec![0.0; nx];
    let mut p = CscBuilder::new(nx, nx, n * m * (m + 1) / 2);
    for j in 0..m {
        for i in 0..n {
            q[j * n + i] = scaled(costs.q_linear(i, j), ln_s[j] - ln_k);
            let qi = costs.q_matrix(i);
            // Column y_ij, rows y_ik for k <= j (upper triangle), increasing with k.
            for k in 0..=j {
                let val = qi[k * m + j];
                if val != 0.0 {
                    let f = (ln_s[k] + ln_s[j] - ln_k).exp();
                    p.push(k * n + i, val * f);
                }
            }
            p.end_column();
        }
    }
    let (a, b) = constraint_rows(n, m, nx, &[], zoom);
    Program {
        p: p.build(),
        q,
        a,
        b,
        cones: vec![ZeroConeT(m), NonnegativeConeT(nx)],
        share: ln_s.iter().map(|l| l.exp()).collect(),
        price_log_scale: ln_s.iter().map(|&l| ln_k - l).collect(),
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

/// The attempts in turn: the user's settings on the scaled program, then variants that
/// get past clarabel's usual stalls (which are chaotic: a program that stalls often solves
/// with its variables zoomed by a power of two). Each entry names what it changes (for the
/// answer's note) and the zoom of the variable scale `s_j = zoom * C_j / n`.
fn attempts(options: &SolveOptions) -> Result<Vec<(&'static str, f64, DefaultSettings<f64>)>> {
    let tol = options.tolerance;
    let base = || {
        let mut b = DefaultSettingsBuilder::default();
        b.verbose(options.verbose)
            .max_iter(options.max_iter)
            .tol_gap_abs(tol)
            .tol_gap_rel(tol)
            .tol_feas(tol);
        b
    };
    let more = options.max_iter.saturating_mul(2);
    let built = [
        ("the given settings", 1.0, base().build()),
        (
            "stronger regularisation and iterative refinement",
            1.0,
            base()
                .max_iter(more)
                .static_regularization_constant(1e-7)
                .iterative_refinement_max_iter(50)
                .iterative_refinement_reltol(1e-15)
                .iterative_refinement_abstol(1e-15)
                .build(),
        ),
        ("variables zoomed by 4", 4.0, base().max_iter(more).build()),
        ("variables zoomed by 1/4", 0.25, base().max_iter(more).build()),
        (
            "no equilibration, shorter steps",
            1.0,
            base()
                .max_iter(more)
                .equilibrate_enable(false)
                .max_step_fraction(0.9)
                .build(),
        ),
    ];
    built
        .into_iter()
        .map(|(what, zoom, s)| {
            s.map(|s| (what, zoom, s))
                .map_err(|e| solver_error("BadSettings", format!("invalid clarabel settings: {e}")))
        })
        .collect()
}

/// Runs the attempts until one is certified optimal; returns the best certified iterate.
fn run(
    build: &dyn Fn(f64) -> Program,
    options: &SolveOptions,
    n: usize,
    m: usize,
    judge: &mut dyn FnMut(Candidate) -> Result<Judged>,
) -> Result<Judged> {
    let nx = n * m;
    let mut best: Option<(Judged, SolverStatus)> = None;
    let mut history: Vec<String> = Vec::new();
    let mut last_error = None;
    let mut prog = build(1.0);
    let mut zoomed = 1.0;
    for (k, (what, zoom, settings)) in attempts(options)?.into_iter().enumerate() {
        if k > 0 && !options.retry {
            break;
        }
        if zoom != zoomed {
            prog = build(zoom);
            zoomed = zoom;
        }
        let mut solver = DefaultSolver::new(&prog.p, &prog.q, &prog.a, &prog.b, &prog.cones, settings)
            .map_err(|e| solver_error("BadInputData", format!("clarabel rejected the conic program: {e}")))?;
        solver.solve();
        let sol = &solver.solution;
        let status = sol.status;
        let line = format!(
            "{status:?} with {what} after {} iterations (primal residual {:.1e}, dual residual {:.1e})",
            sol.iterations, sol.r_prim, sol.r_dual
        );
        if let Some(v) = sol.x[..nx].iter().chain(&sol.z[..m]).find(|v| !v.is_finite()) {
            history.push(line);
            last_error = Some(solver_error(
                format!("{status:?}"),
                format!("clarabel returned a non-finite value ({v}) in its solution"),
            ));
            continue;
        }
        let candidate = unscaled(&prog, &sol.x, &sol.z, n, m, u64::from(sol.iterations));
        history.push(line);
        match judge(candidate) {
            Ok(j) => {
                // The certificate judges: an iterate that passes it needs no retry.
                let done = j.kkt.holds(options.kkt_tolerance);
                if best
                    .as_ref()
                    .is_none_or(|(b, _)| j.kkt.max_violation() < b.kkt.max_violation())
                {
                    best = Some((j, status));
                }
                if done {
                    break;
                }
            }
            Err(e) => {
                last_error = Some(match status {
                    SolverStatus::Solved | SolverStatus::AlmostSolved => e,
                    s => solver_error(format!("{s:?}"), format!("{} ({e})", status_meaning(s))),
                })
            }
        }
    }
    let Some((best, status)) = best else {
        return Err(last_error.unwrap_or_else(|| solver_error("NoIterate", "clarabel produced no iterate")));
    };
    certified(best, status, &history.join("; then "), options)
}

/// The clarabel iterate `(x, z)` after `iterations` in the user's units: demands (clipped
/// at 0: an interior point is >= 0 up to the residual) and prices.
fn unscaled(prog: &Program, sx: &[f64], sz: &[f64], n: usize, m: usize, iterations: u64) -> Candidate {
    let mut x = vec![0.0; n * m];
    for (j, s) in prog.share.iter().enumerate() {
        for (xi, &yi) in x[j * n..(j + 1) * n].iter_mut().zip(&sx[j * n..(j + 1) * n]) {
            *xi = (yi * s).max(0.0);
        }
    }
    let prices = (0..m).map(|j| -sz[j] * prog.price_log_scale[j].exp()).collect();
    Candidate {
        x,
        prices,
        iterations,
        note: None,
    }
}

/// The best iterate if its certificate is within the inaccurate tolerance (with a note of
/// the attempts when it took more than one or clarabel did not call it solved), else the
/// solver error naming the residuals and the attempts (`history`).
fn certified(mut best: Judged, status: SolverStatus, history: &str, options: &SolveOptions) -> Result<Judged> {
    if !best.kkt.holds(options.inaccurate_tolerance) {
        let meaning = match status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => "clarabel's answer fails its KKT certificate",
            s => status_meaning(s),
        };
        return Err(solver_error(
            format!("{status:?}"),
            format!(
                "{meaning}: the best iterate's residuals ({}) exceed the tolerance {:e} [{history}]",
                best.kkt.summary(),
                options.inaccurate_tolerance
            ),
        ));
    }
    if status != SolverStatus::Solved || history.contains("; then ") {
        best.candidate.note = Some(format!("clarabel: {history}"));
    }
    Ok(best)
}

/// Solves separable polynomial costs with clarabel.
pub(crate) fn solve_separable(
    costs: &SeparablePolynomial,
    capacities: &[f64],
    options: &SolveOptions,
    judge: &mut dyn FnMut(Candidate) -> Result<Judged>,
) -> Result<Judged> {
    let build = |zoom| separable_program(costs, capacities, zoom);
    run(&build, options, costs.n_agents(), costs.n_resources(), judge)
}

/// Solves coupled quadratic costs with clarabel.
pub(crate) fn solve_quadratic(
    costs: &CoupledQuadratic,
    capacities: &[f64],
    options: &SolveOptions,
    judge: &mut dyn FnMut(Candidate) -> Result<Judged>,
) -> Result<Judged> {
    let build = |zoom| quadratic_program(costs, capacities, zoom);
    run(&build, options, costs.n_agents(), costs.n_resources(), judge)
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
        let prog = separable_program(&f, &[3.0], 1.0);
        // s = C / n = 1.5; K = the largest mean marginal term p c s^p at y = 1: of x
        // 0.5 * 1.5, of x^2 2 * 1 * 1.5^2, of x^2.5 2.5 * 0.5 * 1.5^2.5, of x^3 3 * 0.5 *
        // 1.5^3 = 5.0625 (the largest). A term c x^p becomes (c s^p / K) y^p.
        let (s, k) = (1.5f64, 5.0625);
        let close = |a: &[f64], b: &[f64]| {
            a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() <= 1e-14 * y.abs().max(1.0))
        };
        let want_q = [s / k, 0.0, s.powi(3) / k, s.powf(2.5) / k];
        assert!(close(&prog.q, &want_q), "{:?} vs {want_q:?}", prog.q);
        assert_eq!(prog.p.colptr, vec![0, 1, 1, 1, 1]);
        assert_eq!(prog.p.rowval, vec![0]);
        assert!(close(&prog.p.nzval, &[4.0 * s * s / k]), "{:?}", prog.p.nzval);
        // rows: 0 capacity, 1..3 y >= 0, 3..6 cone of y_0^3, 6..9 cone of y_1^2.5
        assert_eq!(prog.a.colptr, vec![0, 3, 6, 7, 8]);
        assert_eq!(prog.a.rowval, vec![0, 1, 5, 0, 2, 8, 3, 6]);
        // sum_i y_i = C / s = n.
        assert_eq!(prog.b, vec![2.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0]);
        assert!(close(&prog.share, &[s]) && close(&[prog.price_log_scale[0].exp()], &[k / s]));
        assert!(prog.a.check_format().is_ok() && prog.p.check_format().is_ok());
        assert!(matches!(prog.cones[2], PowerConeT(a) if (a - 1.0 / 3.0).abs() < 1e-15));
        assert!(matches!(prog.cones[3], PowerConeT(a) if a == 0.4));
    }

    #[test]
    fn quadratic_blocks_are_upper_triangular() {
        let f = CoupledQuadratic::new(1, 2, vec![2.0, 1.0, 1.0, 3.0], vec![0.5, 0.0]).unwrap();
        // s = C / n = 1 and K = max(Q_00, Q_11, q_0, q_1) = 3: P = Q / 3, q / 3.
        let prog = quadratic_program(&f, &[1.0, 1.0], 1.0);
        assert_eq!(prog.p.colptr, vec![0, 1, 3]);
        assert_eq!(prog.p.rowval, vec![0, 0, 1]);
        let want = [2.0 / 3.0, 1.0 / 3.0, 1.0];
        assert!(
            prog.p.nzval.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-15),
            "{:?}",
            prog.p.nzval
        );
        assert!((prog.q[0] - 0.5 / 3.0).abs() < 1e-15 && prog.q[1] == 0.0);
        assert!(prog.p.check_format().is_ok());
    }
}
