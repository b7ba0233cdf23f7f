"""Joins the engine's and numpy's CSV into the README's table, over one or more rounds.

    python table.py ENGINE_CSV BASELINE_CSV

Each argument is the text of one or more runs, one after the other, each starting with its
header line (`benches/compare.sh` runs `examples/bench_table` and
`benches/python/numpy_daimd.py` in turn, `ROUNDS` times). Every number printed is the median
over the runs, with the range (min-max) beside it when there is more than one run; a ratio is
the median of the ratios taken within each run (the engine against numpy of the same run,
and the engine's own ratio rows, paired within each timing round by `bench_table`).

The floor beside every engine number is an in-place read-modify-write of `x` and `xbar` of
the run's size (3n elements each, 32 bytes per element) on the same threads, measured in the
same process as the engine, timed in turn with it (`examples/bench_table.rs`).
"""

import csv
import io
import platform
import statistics
import sys


def runs(text):
    """The runs in `text`: a list of lists of rows, a new run at every header line."""
    lines = text.strip().splitlines()
    if not lines:
        return []
    header = lines[0]
    blocks, block = [], []
    for line in lines:
        if line == header and block:
            blocks.append(block)
            block = []
        block.append(line)
    blocks.append(block)
    return [list(csv.DictReader(io.StringIO("\n".join(b)))) for b in blocks]


def cpu_name():
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def spread(values, fmt="{:.3f}", suffix=""):
    """The median of `values`, and their range when there is more than one."""
    values = [v for v in values if v is not None]
    if not values:
        return "-"
    med = fmt.format(statistics.median(values)) + suffix
    if len(values) == 1:
        return med
    return f"{med} ({fmt.format(min(values))}-{fmt.format(max(values))})"


def keyed(run):
    """A run's rows by (kind, algorithm, n, threads)."""
    return {(r["kind"], r["algorithm"], r["n"], r["threads"]): r for r in run}


def column(engine, key, name):
    """Column `name` of row `key` in every run that has it, as floats."""
    return [float(k[key][name]) for k in engine if key in k]


def main():
    engine = [keyed(r) for r in runs(sys.argv[1])]
    baseline = [{r["n"]: float(r["ns_per_update"]) for r in run} for run in runs(sys.argv[2])]
    if not engine:
        sys.exit("table.py: no engine rows")
    first = engine[0]
    triad = next(r for k, r in first.items() if k[0] == "triad")
    bw = [float(r["gbytes_per_s"]) for k in engine for key, r in k.items() if key[0] == "triad"]
    rounds = len(engine)
    print(f"machine: {cpu_name()}, {triad['threads']} threads; {rounds} run(s), medians "
          f"(min-max); STREAM triad (all threads) {spread(bw, '{:.1f}')} GB/s")
    print()
    print("| algorithm | n | engine ns/update | floor ns/update | engine/floor | bytes/update | GB/s "
          "| fraction of floor | numpy ns/update | speed-up vs numpy | S/D |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    steps = [k for k in first if k[0] == "step"]
    for key in steps:
        _, algorithm, n, threads = key
        ns = column(engine, key, "ns_per_update")
        numpy, speedup = "-", "-"
        if algorithm == "deterministic" and baseline:
            base = [b[n] for b in baseline if n in b]
            numpy = spread(base, "{:.2f}")
            # Run i of the engine against run i of numpy: they ran in turn.
            speedup = spread([b[n] / float(k[key]["ns_per_update"])
                              for k, b in zip(engine, baseline) if key in k and n in b], "{:.0f}", "x")
        sd = "-"
        if algorithm == "stochastic":
            sd = spread(column(engine, ("stochastic_over_deterministic", "-", n, threads), "ns_per_update"),
                        "{:.2f}")
        print(f"| {algorithm} | {n} | {spread(ns)} | {spread(column(engine, key, 'floor_ns_per_update'))} | "
              f"{spread(column(engine, key, 'engine_over_floor'), '{:.2f}')} | "
              f"{spread(column(engine, key, 'bytes_per_update'), '{:.1f}')} | "
              f"{spread(column(engine, key, 'gbytes_per_s'), '{:.1f}')} | "
              f"{spread(column(engine, key, 'fraction_of_floor'), '{:.2f}')} | {numpy} | {speedup} | {sd} |")
    one, two = ("threads", "deterministic", "1000000", "1"), ("threads", "deterministic", "1000000", "2")
    if one in first and two in first:
        speed = column(engine, ("threads_speedup", "-", "1000000", "2"), "ns_per_update")
        print()
        print(f"threads at n = 10^6 (D-AIMD, alternated with each other and the floor): 1 thread "
              f"{spread(column(engine, one, 'ns_per_update'))} ns/update (floor "
              f"{spread(column(engine, one, 'floor_ns_per_update'))}, fraction of floor "
              f"{spread(column(engine, one, 'fraction_of_floor'), '{:.2f}')}), 2 threads "
              f"{spread(column(engine, two, 'ns_per_update'))} ns/update (floor "
              f"{spread(column(engine, two, 'floor_ns_per_update'))}, fraction of floor "
              f"{spread(column(engine, two, 'fraction_of_floor'), '{:.2f}')}), speed-up "
              f"{spread(speed, '{:.2f}', 'x')}")
    delays = {k[0]: k for k in first if k[0] in ("delay_1", "delay_4")}
    if len(delays) == 2:
        d1, d4 = delays["delay_1"], delays["delay_4"]
        ratio = column(engine, ("delay_ratio", "-", d1[2], d1[3]), "ns_per_update")
        print()
        print(f"delayed feedback at n = 10^6 (D-AIMD, {d1[3]} threads, alternated): d = 1 "
              f"{spread(column(engine, d1, 'ns_per_update'))} ns/update, d = 4 "
              f"{spread(column(engine, d4, 'ns_per_update'))} ns/update in blocks of 4 steps "
              f"(same numbers), d = 4 / d = 1 {spread(ratio)}")


if __name__ == "__main__":
    main()
