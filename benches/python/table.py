"""Joins the engine's and numpy's CSV (given as two strings) into the README's table.

The floor beside every engine number is an in-place read-modify-write of `x` and `xbar` of
the run's size (3n elements each, 32 bytes per element) on the same threads, measured in the
same process as the engine (`examples/bench_table.rs`).
"""

import csv
import io
import platform
import sys


def rows(text):
    return list(csv.DictReader(io.StringIO(text)))


def cpu_name():
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def main():
    engine, baseline = rows(sys.argv[1]), rows(sys.argv[2])
    numpy_ns = {r["n"]: float(r["ns_per_update"]) for r in baseline}
    triad = next(r for r in engine if r["kind"] == "triad")
    threads = {r["threads"]: r for r in engine if r["kind"] == "threads"}
    print(f"machine: {cpu_name()}, {triad['threads']} threads; STREAM triad (all threads) "
          f"{triad['gbytes_per_s']} GB/s")
    print()
    print("| algorithm | n | engine ns/update | floor ns/update | engine/floor | bytes/update | GB/s "
          "| fraction of floor | numpy ns/update | speed-up vs numpy |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in engine:
        if r["kind"] != "step":
            continue
        ns = float(r["ns_per_update"])
        base = numpy_ns.get(r["n"]) if r["algorithm"] == "deterministic" else None
        ratio = f"{base / ns:.0f}x" if base else "-"
        base_s = f"{base:.2f}" if base else "-"
        print(f"| {r['algorithm']} | {r['n']} | {ns:.3f} | {r['floor_ns_per_update']} | {r['engine_over_floor']} | "
              f"{r['bytes_per_update']} | {r['gbytes_per_s']} | {r['fraction_of_floor']} | {base_s} | {ratio} |")
    if "1" in threads and "2" in threads:
        one, two = threads["1"], threads["2"]
        print()
        print(f"threads at n = 10^6 (D-AIMD): 1 thread {one['ns_per_update']} ns/update (floor "
              f"{one['floor_ns_per_update']}, engine/floor {one['engine_over_floor']}), 2 threads "
              f"{two['ns_per_update']} ns/update (floor {two['floor_ns_per_update']}, engine/floor "
              f"{two['engine_over_floor']}), speed-up "
              f"{float(one['ns_per_update']) / float(two['ns_per_update']):.2f}x")
    delays = {r["kind"]: r for r in engine if r["kind"].startswith("delay")}
    if {"delay_1", "delay_4", "delay_ratio"} <= delays.keys():
        d1, d4 = delays["delay_1"], delays["delay_4"]
        print()
        print(f"delayed feedback at n = 10^6 (D-AIMD, {d1['threads']} threads, alternated): d = 1 "
              f"{d1['ns_per_update']} ns/update, d = 4 {d4['ns_per_update']} ns/update in blocks of 4 steps "
              f"(same numbers), d = 4 / d = 1 {delays['delay_ratio']['ns_per_update']}")


if __name__ == "__main__":
    main()
