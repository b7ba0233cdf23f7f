#!/usr/bin/env bash
# The performance table of the README: engine against the memory floor (triad, measured in
# the same process) and against a numpy baseline, on the same population sizes.
# Needs Rust and Python 3; installs numpy into .venv-bench. Takes a few minutes.
set -euo pipefail
cd "$(dirname "$0")/.."
sizes="${*:-60 1000 10000 100000 1000000}"
cargo build --release --quiet --example bench_table
[ -x .venv-bench/bin/python ] || python3 -m venv .venv-bench
.venv-bench/bin/python -m pip install --quiet numpy
engine=$(./target/release/examples/bench_table $sizes)
baseline=$(.venv-bench/bin/python benches/python/numpy_daimd.py $sizes)
.venv-bench/bin/python benches/python/table.py "$engine" "$baseline"
