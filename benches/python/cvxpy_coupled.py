"""CVXPY side of the coupled-quadratic optimum comparison (``benches/coupled.sh``).

Solves the instances ``crates/aimd-core/examples/coupled_optimum.rs --dump DIR`` wrote (raw little-endian
f64: ``n<N>_Q.f64`` the ``n`` row-major 3 x 3 blocks, ``n<N>_q.f64`` agent-major ``n x 3``,
``n<N>_C.f64`` the capacities) with a vectorised CVXPY model through Clarabel: one variable
of ``3n`` entries, the block-diagonal sparse matrix of the Cholesky factors ``L_i'`` (``Q_i =
L_i L_i'``), one ``sum_squares``, the capacity rows as one sparse matrix. Prints CSV
``n,method,median_s,repeats,iterations,objective`` (``iterations``: Clarabel's) with the median wall time of ``prob.solve()``
(canonicalisation included; the model is built anew for every repeat, outside the timing, so
CVXPY's cache of a solved problem plays no part).

Usage: ``python benches/python/cvxpy_coupled.py DIR n1 n2 ...`` (needs numpy, scipy, cvxpy).
"""

import pathlib
import statistics
import sys
import time

import cvxpy as cp
import numpy as np
import scipy.sparse as sp


def load(directory: pathlib.Path, n: int):
    q_mat = np.fromfile(directory / f"n{n}_Q.f64", dtype="<f8").reshape(n, 3, 3)
    q_lin = np.fromfile(directory / f"n{n}_q.f64", dtype="<f8").reshape(n, 3)
    caps = np.fromfile(directory / f"n{n}_C.f64", dtype="<f8")
    return q_mat, q_lin, caps


def model(q_mat, q_lin, caps):
    n, m = q_lin.shape
    chol = np.linalg.cholesky(q_mat)  # lower: Q_i = L_i L_i'
    blocks = sp.block_diag(list(np.transpose(chol, (0, 2, 1))), format="csr")  # L_i' per agent
    rows = sp.kron(np.ones((1, n)), sp.eye(m), format="csr")  # row j sums x[i * m + j]
    x = cp.Variable(n * m, nonneg=True)  # agent-major: x[i * m + j]
    objective = 0.5 * cp.sum_squares(blocks @ x) + q_lin.reshape(-1) @ x
    return cp.Problem(cp.Minimize(objective), [rows @ x == caps]), x


def main() -> None:
    directory = pathlib.Path(sys.argv[1])
    sizes = [int(a) for a in sys.argv[2:]]
    print("n,method,median_s,repeats,iterations,objective")
    for n in sizes:
        q_mat, q_lin, caps = load(directory, n)
        repeats = 5 if n <= 1_000 else 3
        times, value, iterations = [], None, None
        for _ in range(repeats):
            prob, _ = model(q_mat, q_lin, caps)
            t = time.perf_counter()
            prob.solve(solver=cp.CLARABEL)
            times.append(time.perf_counter() - t)
            if prob.status not in ("optimal", "optimal_inaccurate"):
                raise SystemExit(f"n = {n}: CVXPY status {prob.status}")
            value, iterations = prob.value, prob.solver_stats.num_iters
        print(f"{n},cvxpy+clarabel,{statistics.median(times):.6f},{repeats},{iterations},{value:.15e}", flush=True)


if __name__ == "__main__":
    main()
