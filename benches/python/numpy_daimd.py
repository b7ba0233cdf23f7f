"""The numpy baseline: the strongest reasonable vectorised D-AIMD step for the paper's
tourist population (docs/model.md section 5), timed per agent-resource-step.

What makes it careful rather than straightforward:

- State is resource-major, shape (3, n), so each resource is one contiguous row and the
  increase, the decrease and the average are in-place ufuncs (``out=``) on preallocated
  buffers: no temporaries are allocated inside a step.
- The scaling factor ``Gamma_j f_ij'(xbar) / xbar`` is evaluated directly as the polynomial
  ``A + B y + C y^2`` (RAM, CPU: powers 2, 4, 6) or ``A + B y + C y^3`` (disk: powers
  2, 4, 8) in ``y = xbar^2`` by Horner's rule, with ``Gamma_j`` and the powers folded into
  ``A, B, C`` once: no ``**`` with float exponents and no division by ``xbar``. At
  ``xbar = 0`` it gives ``A``, the limit of docs/model.md section 2.2 (``Gamma_j`` times twice the quadratic
  coefficient), with no special case. The coefficients are >= 0, so ``lambda`` only needs
  clamping at 1.
- The decrease factor ``lambda beta + 1 - lambda`` is ``1 + lambda (beta - 1)``; the
  average ``((k+1) xbar + x) / (k+2)`` multiplies by the reciprocal, once per step and
  over all resources in one call; only the resources with an event evaluate a gradient.

How it was checked: ``crates/aimd-py/tests/test_numpy_baseline.py`` runs this step on
``aimd.Agents.tourist(60).terms()`` against ``aimd.simulate`` (D-AIMD, delay 1) for 3,000
steps: the same capacity events every step and demands and averages equal to 1e-12
relative (not bit for bit: the rounding of the Horner form, the reciprocal and numpy's
pairwise sums differs from the engine's).

Usage: python numpy_daimd.py n1 n2 ...   (prints CSV: n,ns_per_update)
"""

import sys
import time

import numpy as np

ALPHA = np.array([0.025, 0.02, 0.0225])
BETA = np.array([0.7, 0.85, 0.75])
GAMMA = np.array([1 / 90] * 3)
CAP60 = np.array([32.0, 20.0, 25.0])
# The top power of each resource's cost: g/x = A + B y + C y^top in y = x^2.
TOP = (2, 2, 3)


def draw(n, seed=1):
    """The tourist population drawn with numpy: the terms as (agent, resource, coef, power)."""
    rng = np.random.default_rng(seed)
    a = rng.integers(1, 26, n).astype(float)
    b = rng.integers(1, 21, n).astype(float)
    c = rng.integers(1, 16, n).astype(float)
    d = rng.integers(1, 11, n).astype(float)
    t = rng.integers(0, 3, n)
    one, two, three = t == 0, t == 1, t == 2
    i = np.arange(n)
    terms = [
        # type 1: a (x1^2 + x1^4/2) + b (2 x2^4 + x2^6/2) + c (x3^2 + x3^4/4) + d x3^8/8
        (one, 0, a, 2), (one, 0, a / 2, 4), (one, 1, 2 * b, 4), (one, 1, b / 2, 6),
        (one, 2, c, 2), (one, 2, c / 4, 4), (one, 2, d / 8, 8),
        # type 2: a x1^2 + b (x2^2 + x2^4/2) + (3/2) c x3^4
        (two, 0, a, 2), (two, 1, b, 2), (two, 1, b / 2, 4), (two, 2, 1.5 * c, 4),
        # type 3: a x1^6/3 + b x2^2 + c x3^2 + d (x2^6/6 + x3^4/8)
        (three, 0, a / 3, 6), (three, 1, b, 2), (three, 1, d / 6, 6), (three, 2, c, 2), (three, 2, d / 8, 4),
    ]
    cols = [[], [], [], []]
    for who, j, coef, p in terms:
        cols[0].append(i[who])
        cols[1].append(np.full(who.sum(), j))
        cols[2].append(coef[who])
        cols[3].append(np.full(who.sum(), float(p)))
    return {k: np.concatenate(v) for k, v in zip(("agent", "resource", "coef", "power"), cols)}


def scaling_coefficients(n, terms, gamma=GAMMA):
    """``A, B, C`` of shape (3, n) with ``Gamma_j f'_ij(x) / x = A + B y + C y^TOP[j]``,
    ``y = x^2``, from terms ``coef * x^power`` (powers 2, 4 and the resource's top power)."""
    abc = np.zeros((3, 3, n))
    i, j = np.asarray(terms["agent"], dtype=np.int64), np.asarray(terms["resource"], dtype=np.int64)
    c, p = np.asarray(terms["coef"], dtype=float), np.asarray(terms["power"], dtype=float)
    top = 2.0 * np.take(TOP, j) + 2.0
    slot = np.select([p == 2.0, p == 4.0, p == top], [0, 1, 2], -1)
    if (slot < 0).any():
        bad = np.flatnonzero(slot < 0)[0]
        raise ValueError(f"power {p[bad]} in resource {j[bad]}: this baseline handles the tourist powers only")
    np.add.at(abc, (slot, j, i), np.take(gamma, j) * p * c)
    return abc


class DAimd:
    """D-AIMD (delay 1) on preallocated (3, n) arrays."""

    def __init__(self, abc, capacity, alpha=ALPHA, beta=BETA):
        n = abc.shape[2]
        self.a, self.b, self.c = abc
        self.capacity = np.asarray(capacity, dtype=float)
        self.alpha, self.beta_minus_one = alpha, beta - 1.0
        self.x = np.zeros((3, n))
        self.xbar = np.zeros((3, n))
        self.y = np.empty(n)
        self.t = np.empty(n)
        self.totals = np.zeros(3)
        self.sent = np.zeros(3, dtype=bool)  # S(k), computed from x(k-1)
        self.sent_acted = self.sent  # the bits the last step acted on
        self.events = np.zeros(3, dtype=np.int64)  # one-bits sent so far
        self.k = 0

    def step(self):
        x, xbar, y, t = self.x, self.xbar, self.y, self.t
        acting = self.sent_acted = self.sent
        self.sent = self.totals > self.capacity  # the control unit sees x(k) now
        self.events += self.sent
        for j in range(3):
            if acting[j]:
                np.multiply(xbar[j], xbar[j], out=y)
                np.multiply(self.c[j], y, out=t)
                if TOP[j] == 3:
                    t *= y
                t += self.b[j]
                t *= y
                t += self.a[j]
                np.minimum(t, 1.0, out=t)  # lambda
                t *= self.beta_minus_one[j]
                t += 1.0
                x[j] *= t
            else:
                x[j] += self.alpha[j]
        xbar *= self.k + 1.0
        xbar += x
        xbar *= 1.0 / (self.k + 2.0)
        x.sum(axis=1, out=self.totals)
        self.k += 1


def run(n, steps, warm=200):
    d = DAimd(scaling_coefficients(n, draw(n)), CAP60 * n / 60)
    for _ in range(warm):
        d.step()
    times = []
    for _ in range(5):
        t = time.perf_counter()
        for _ in range(steps):
            d.step()
        times.append((time.perf_counter() - t) / steps)
    return float(np.median(times))


def main():
    sizes = [int(a) for a in sys.argv[1:]] or [60, 1000, 10000, 100000, 1000000]
    print("n,ns_per_update")
    for n in sizes:
        steps = max(3, min(2000, int(3e6 / (3 * n))))
        sec = run(n, steps, warm=min(200, 20 + steps))
        print(f"{n},{sec / (3 * n) * 1e9:.3f}")


if __name__ == "__main__":
    main()
