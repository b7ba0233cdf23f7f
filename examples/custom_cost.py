"""A cost written in Python: agent i pays w_i * (x_RAM^2 + x_CPU^2 + x_disk^2), w_i = i + 1.

    python examples/custom_cost.py
    python examples/custom_cost.py --steps 2000

The engine calls the two functions once per step with an event (and per recorded step), for
the whole population at once, through the same block trait as the native cost families. The
same costs are also expressible natively (separable terms with power 2), so the example solves
x* on that twin and checks that D-AIMD's averages under the Python cost approach it: with
these weights x*_ij is proportional to 1 / w_i. The Python cost's own optimum (the dual
method, which needs only the two functions) agrees with the twin's.
"""

from __future__ import annotations

import argparse

import numpy as np

import aimd

N = 60


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20_000)
    args = ap.parse_args()

    resources = aimd.Resource.paper()
    m = len(resources)
    w = np.arange(1.0, N + 1.0)[:, None]  # (n, 1): agent i weighs i + 1

    def gradient(x: np.ndarray, agents: slice) -> np.ndarray:
        return 2.0 * w[agents] * x

    def cost(x: np.ndarray, agents: slice) -> np.ndarray:
        return (w[agents] * x * x).sum(axis=1)

    custom = aimd.Scenario(resources, aimd.Agents.custom(N, m, gradient=gradient, cost=cost))

    # The native twin: coefficient w_i on x_ij^2 for every agent and resource.
    agent = np.repeat(np.arange(N), m)
    resource = np.tile(np.arange(m), N)
    twin = aimd.Scenario(resources, aimd.Agents.from_terms(agent, resource, w[agent, 0], np.full(N * m, 2.0)))
    reference = aimd.optimum(twin)

    r = aimd.simulate(custom, "deterministic", steps=args.steps, record_every=args.steps, optimum=reference)
    rel = np.abs(r.average - reference.x).sum(axis=0) / reference.x.sum(axis=0)
    print(reference)
    print("relative distance to x* per resource:", rel.round(4))
    print("cost ratio:", round(float(r.timeseries["cost_ratio"][-1]), 5))
    print("x* of agents 0, 1, 59 (RAM):", reference.x[[0, 1, 59], 0].round(4), "(proportional to 1/w)")
    own = aimd.optimum(custom)  # the dual method on the Python functions themselves
    gap = float(np.abs(own.x - reference.x).max() / reference.x.max())
    print(f"x* of the Python cost ({own.method}, {own.status}): relative difference from the twin's {gap:.1e}")


if __name__ == "__main__":
    main()
