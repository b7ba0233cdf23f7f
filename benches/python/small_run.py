"""Wall time of one small run through the Python API: the small-population target, through Python.

The paper's scenario (60 tourist agents, ``aimd.Scenario.paper(seed=1)``, the agents of the
Rust examples `steps` and `sweep_timing`), D-AIMD, 10,000 steps,
no optimum, one record (at the last step): ``aimd.simulate`` called ``--repeats`` times after
one warm-up call, and the median, minimum and maximum wall time printed in milliseconds,
with the median CPU time of the calling thread (a run of 60 agents steps on that thread:
its CPU time is what waiting for a busy core does not add to).
Build the module in release mode first (``maturin develop --release -m
crates/aimd-py/Cargo.toml``): a debug build is many times slower. On a machine shared with
other work, quote the median and say so.

    python benches/python/small_run.py [--steps 10000] [--repeats 21] [--algorithm deterministic] [--threads T]
"""

import argparse
import statistics
import time

import aimd


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=10_000)
    p.add_argument("--repeats", type=int, default=21)
    p.add_argument("--algorithm", default="deterministic")
    p.add_argument("--threads", type=int, default=None,
                   help="threads= of simulate (default: not given; 60 agents run on the calling thread)")
    a = p.parse_args()
    scenario = aimd.Scenario.paper(seed=1)

    def once():
        t, c = time.perf_counter(), time.thread_time()
        r = aimd.simulate(
            scenario,
            a.algorithm,
            steps=a.steps,
            record_every=a.steps,
            optimum=False,
            **({} if a.threads is None else {"threads": a.threads}),
        )
        return time.perf_counter() - t, time.thread_time() - c, r

    _, _, r = once()  # warm-up: first-call costs (allocator, thread pool) are not the run's
    assert r.complete and r.steps == a.steps, "the run went to its end"
    runs = [once()[:2] for _ in range(a.repeats)]
    ms = sorted(1e3 * w for w, _ in runs)
    cpu = statistics.median(1e3 * c for _, c in runs)
    print(
        f"aimd.simulate, paper scenario ({scenario.n_agents} agents), {a.algorithm}, "
        f"{a.steps} steps, one record, no optimum, threads={a.threads}, {a.repeats} runs: "
        f"median {statistics.median(ms):.2f} ms (min {ms[0]:.2f}, max {ms[-1]:.2f}); "
        f"CPU time of the calling thread, median {cpu:.2f} ms"
    )


if __name__ == "__main__":
    main()
