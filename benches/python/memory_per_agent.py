"""Peak memory of a whole run through the Python API, per agent.

For each population size, a fresh Python process builds the paper's tourist scenario with
capacities scaled to n (m = 3), runs D-AIMD through ``aimd.simulate`` (no optimum, one
record at the last step) and reports its peak resident set (``ru_maxrss``): the engine,
the costs, the results handed to Python, everything. ``bytes_per_agent`` is that peak over
n; ``above_import`` subtracts the peak of the same process right after ``import aimd``
(the interpreter and numpy, about 30-40 MB, which dominate at small n).

Usage: python memory_per_agent.py [--steps K] [--threads T] n1 n2 ...
(default 10^6 and 10^7 agents, 20 steps; prints CSV).
"""

import argparse
import subprocess
import sys

CHILD = r"""
import resource, sys, time
import aimd
n, steps, threads = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
threads = None if threads == "all" else int(threads)
kib = lambda: resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # Linux: KiB
base = kib()
t0 = time.perf_counter()
res = [aimd.Resource(r.name, r.capacity * n / 60, r.alpha, r.beta, r.gamma_norm) for r in aimd.Resource.paper()]
scenario = aimd.Scenario(res, aimd.Agents.tourist(n, seed=1))
t1 = time.perf_counter()
r = aimd.simulate(scenario, "deterministic", steps=steps, record_every=steps, optimum=False, threads=threads)
t2 = time.perf_counter()
assert r.steps == steps and r.demand.shape == (n, 3) and r.gradient.shape == (n, 3)
print(n, steps, base * 1024, kib() * 1024, t1 - t0, (t2 - t1) / steps, r.wall_seconds / steps)
"""


def measure(n, steps, threads):
    out = subprocess.run([sys.executable, "-c", CHILD, str(n), str(steps), threads],
                         check=True, capture_output=True, text=True).stdout.split()
    _, _, base, peak, build, per_step, engine_step = out
    return int(base), int(peak), float(build), float(per_step), float(engine_step)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("sizes", nargs="*", type=int, default=[1_000_000, 10_000_000])
    p.add_argument("--steps", type=int, default=20)
    p.add_argument("--threads", default="all")
    a = p.parse_args()
    print("n,steps,peak_rss_bytes,bytes_per_agent,above_import_bytes_per_agent,build_s,s_per_step")
    for n in a.sizes:
        base, peak, build, per_step, _ = measure(n, a.steps, a.threads)
        print(f"{n},{a.steps},{peak},{peak / n:.1f},{(peak - base) / n:.1f},{build:.2f},{per_step:.4f}")


if __name__ == "__main__":
    main()
