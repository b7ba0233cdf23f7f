"""The engine through the Python API against the numpy baseline, in one process ("through Python").

For each n: the paper's resources with capacities scaled to n and n tourist agents, D-AIMD,
delay 1, no optimum, one record. The engine's time per step is taken in a steady state as
the difference of ``aimd.simulate`` calls of ``short`` and ``long`` steps over their
difference (so neither the call's fixed costs nor the scenario's set-up count; ``--steps``
sets ``short``, ``long`` is twice it). Each length is run three times, alternated, and the
fastest of each is taken: a busy machine only ever adds time, so the minimum is the estimate
least moved by it. A round whose difference is not clearly positive (the long runs' spread
as large as the difference itself) is too noisy to give a time and is left out; a size with
no such round prints ``too noisy`` instead of a number, never a negative or meaningless
time. numpy's is `numpy_daimd.py`'s own step over its own
draw of the population, warmed up by 200 steps, timed over about 3x10^7 updates (at least 10
steps, at most ``short``). Each
round times the engine and then numpy; printed are the medians over the rounds (and their
ranges, `table.py`'s `spread`) and the median of the per-round ratios numpy / engine.

Build the module in release mode first (``pip install ./crates/aimd-py`` builds it so;
``maturin develop`` without ``--release`` gives a debug build many times slower).

    python benches/python/through_python.py [--rounds 5] [--steps S] n1 n2 ...
"""

import argparse
import time

import aimd
# Beside this script (its directory is the first entry of sys.path when it runs).
import numpy_daimd as np_mod
from table import spread


def scenario(n):
    resources = [aimd.Resource(r.name, r.capacity * n / 60, r.alpha, r.beta, r.gamma_norm)
                 for r in aimd.Resource.paper()]
    return aimd.Scenario(resources, aimd.Agents.tourist(n, seed=1))


def engine_seconds_per_step(s, short):
    """The engine's seconds per step, or None when the machine was too noisy to tell."""
    def once(steps):
        t = time.perf_counter()
        r = aimd.simulate(s, "deterministic", steps=steps, record_every=steps, optimum=False)
        elapsed = time.perf_counter() - t
        assert r.complete and r.steps == steps, "the run went to its end"
        return elapsed

    shorts, longs = [], []
    for _ in range(3):
        shorts.append(once(short))
        longs.append(once(2 * short))
    difference = min(longs) - min(shorts)
    if difference <= max(longs) - min(longs):
        return None
    return difference / short


def numpy_seconds_per_step(d, steps):
    t = time.perf_counter()
    for _ in range(steps):
        d.step()
    return (time.perf_counter() - t) / steps


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("sizes", type=int, nargs="*", default=[60, 1_000_000])
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--steps", type=int, default=None,
                   help="steps of the shorter engine run (default: about 3x10^7 updates, 100 to 10,000)")
    a = p.parse_args()
    if a.rounds < 1:
        p.error(f"--rounds must be at least 1, got {a.rounds}")
    print("n,engine_ns_per_update,numpy_ns_per_update,numpy_over_engine  (medians over rounds, ranges)")
    for n in a.sizes:
        if n < 1:
            p.error(f"a population size must be at least 1, got {n}")
        short = a.steps or max(100, min(10_000, int(3e7 / (3 * n))))
        s = scenario(n)
        d = np_mod.DAimd(np_mod.scaling_coefficients(n, np_mod.draw(n)), np_mod.CAP60 * n / 60)
        for _ in range(200):
            d.step()
        engine_seconds_per_step(s, min(short, 100))  # warm-up: first-call costs
        eng, base = [], []
        for _ in range(a.rounds):
            eng.append(engine_seconds_per_step(s, short))
            base.append(numpy_seconds_per_step(d, max(10, min(short, int(3e7 / (3 * n))))))
        ns = [1e9 * e / (3 * n) for e in eng if e is not None]
        nb = [1e9 * b / (3 * n) for b in base]
        ratio = [b / e for e, b in zip(eng, base) if e is not None]
        if ns:
            print(f"{n},{spread(ns)},{spread(nb, '{:.2f}')},{spread(ratio, '{:.0f}')}")
        else:
            print(f"{n},too noisy,{spread(nb, '{:.2f}')},too noisy")


if __name__ == "__main__":
    main()
