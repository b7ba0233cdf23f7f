"""The numpy baseline: the straightforward vectorised D-AIMD step a researcher would write
for the paper's tourist population (SPEC.md section 5), timed per agent-resource-step.

Usage: python numpy_daimd.py n1 n2 ...   (prints CSV: n,ns_per_update)
"""

import sys
import time

import numpy as np

ALPHA = np.array([0.025, 0.02, 0.0225])
BETA = np.array([0.7, 0.85, 0.75])
GAMMA = np.array([1 / 90] * 3)
CAP60 = np.array([32.0, 20.0, 25.0])


def population(n, seed=1):
    """Coefficients per resource and power, shape (n, 3) each, for powers below."""
    rng = np.random.default_rng(seed)
    a = rng.integers(1, 26, n).astype(float)
    b = rng.integers(1, 21, n).astype(float)
    c = rng.integers(1, 16, n).astype(float)
    d = rng.integers(1, 11, n).astype(float)
    t = rng.integers(0, 3, n)
    one, two, three = t == 0, t == 1, t == 2
    z = np.zeros(n)
    # RAM powers (2, 4, 6); CPU powers (2, 4, 6); disk powers (2, 4, 8)
    ram = np.stack([np.where(one | two, a, z), np.where(one, a / 2, z), np.where(three, a / 3, z)], axis=1)
    cpu = np.stack([np.where(two | three, b, z), np.where(one, 2 * b, z) + np.where(two, b / 2, z),
                    np.where(one, b / 2, z) + np.where(three, d / 6, z)], axis=1)
    disk = np.stack([np.where(one | three, c, z), np.where(one, c / 4, z) + np.where(two, 1.5 * c, z)
                     + np.where(three, d / 8, z), np.where(one, d / 8, z)], axis=1)
    powers = [np.array([2.0, 4.0, 6.0]), np.array([2.0, 4.0, 6.0]), np.array([2.0, 4.0, 8.0])]
    return [ram, cpu, disk], powers


def gradient(coefs, powers, xbar):
    g = np.empty_like(xbar)
    for j in range(3):
        g[:, j] = (coefs[j] * powers[j] * xbar[:, j:j + 1] ** (powers[j] - 1)).sum(axis=1)
    return g


def run(n, steps, warm=200):
    coefs, powers = population(n)
    cap = CAP60 * n / 60
    x = np.zeros((n, 3))
    xbar = np.zeros((n, 3))
    s = np.zeros(3, dtype=bool)
    times = []

    def step(k, x, xbar, s):
        g = gradient(coefs, powers, xbar)
        with np.errstate(divide="ignore", invalid="ignore"):
            lam = np.clip(GAMMA * g / xbar, 0.0, 1.0)
        lam = np.where(xbar > 0, lam, 1.0)
        x_new = np.where(s, (lam * BETA + 1 - lam) * x, x + ALPHA)
        xbar = ((k + 1) * xbar + x_new) / (k + 2)
        s = x.sum(axis=0) > cap  # the control unit saw x(k): delay 1
        return x_new, xbar, s

    for k in range(warm):
        x, xbar, s = step(k, x, xbar, s)
    k = warm
    for _ in range(5):
        t = time.perf_counter()
        for _ in range(steps):
            x, xbar, s = step(k, x, xbar, s)
            k += 1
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
