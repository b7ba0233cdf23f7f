"""Joins the engine's and numpy's CSV (given as two strings) into the README's table."""

import csv
import io
import platform
import sys


def rows(text):
    return list(csv.DictReader(io.StringIO(text)))


def main():
    engine, baseline = rows(sys.argv[1]), rows(sys.argv[2])
    numpy_ns = {r["n"]: float(r["ns_per_update"]) for r in baseline}
    triad = next(r for r in engine if r["kind"] == "triad")
    threads = {r["threads"]: float(r["ns_per_update"]) for r in engine if r["kind"] == "threads"}
    print(f"machine: {platform.machine()}, {platform.processor() or 'cpu'}; triad {triad['gbytes_per_s']} GB/s")
    print()
    print("| algorithm | n | engine ns/update | numpy ns/update | speed-up vs numpy | bytes/update | GB/s | fraction of triad |")
    print("|---|---|---|---|---|---|---|---|")
    for r in engine:
        if r["kind"] != "step":
            continue
        ns = float(r["ns_per_update"])
        base = numpy_ns.get(r["n"]) if r["algorithm"] == "deterministic" else None
        ratio = f"{base / ns:.0f}x" if base else "-"
        base_s = f"{base:.2f}" if base else "-"
        print(f"| {r['algorithm']} | {r['n']} | {ns:.3f} | {base_s} | {ratio} | {r['bytes_per_update']} | "
              f"{r['gbytes_per_s']} | {float(r['fraction_of_triad']):.2f} |")
    if "1" in threads and "2" in threads:
        print()
        print(f"threads at n = 10^6 (D-AIMD): 1 thread {threads['1']:.3f} ns/update, 2 threads {threads['2']:.3f} "
              f"ns/update, speed-up {threads['1'] / threads['2']:.2f}x")


if __name__ == "__main__":
    main()
