#!/usr/bin/env bash
# The performance table of the README: engine against the memory floor (measured in the same
# process, timed in turn with the engine) and against a numpy baseline, on the same
# population sizes, over ROUNDS runs of each (default 5; the engine and numpy in turn), with
# the medians and ranges over the runs.
# Needs Rust and Python 3; installs numpy into .venv-bench. Takes a few minutes.
#   bash benches/compare.sh [n1 n2 ...]        ROUNDS=1 bash benches/compare.sh 1000000
set -euo pipefail
cd "$(dirname "$0")/.."
sizes="${*:-60 1000 10000 100000 1000000}"
rounds="${ROUNDS:-5}"
[[ "$rounds" =~ ^[1-9][0-9]*$ ]] || { echo "compare.sh: ROUNDS must be a whole number >= 1, got '$rounds'" >&2; exit 2; }
# The maximum-speed build (Cargo.toml's `dist` profile: fat LTO, one codegen unit).
cargo build --profile dist --quiet --example bench_table
[ -x .venv-bench/bin/python ] || python3 -m venv .venv-bench
.venv-bench/bin/python -m pip install --quiet numpy
engine="" baseline=""
for ((r = 1; r <= rounds; r++)); do
    echo "compare.sh: run $r of $rounds" >&2
    engine+=$(./target/dist/examples/bench_table $sizes)$'\n'
    baseline+=$(.venv-bench/bin/python benches/python/numpy_daimd.py $sizes)$'\n'
done
.venv-bench/bin/python benches/python/table.py "$engine" "$baseline"
