#!/usr/bin/env bash
# The coupled-quadratic optimum comparison of the README: the dual decomposition and
# clarabel's conic program (crates/aimd-core/examples/coupled_optimum.rs) against a vectorised CVXPY model
# through Clarabel (benches/python/cvxpy_coupled.py) on the very same instances; prints CSV.
# Needs Rust and Python 3; installs numpy, scipy and cvxpy into .venv-bench.
set -euo pipefail
cd "$(dirname "$0")/.."
sizes="${*:-1000 10000 100000}"
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
cargo build --release --quiet -p aimd-core --example coupled_optimum
[ -x .venv-bench/bin/python ] || python3 -m venv .venv-bench
.venv-bench/bin/python -m pip install --quiet numpy scipy cvxpy
./target/release/examples/coupled_optimum --dump "$dir" --clarabel-max 10000 $sizes
# The conic models (clarabel, CVXPY) up to 10^4 agents: at 10^5 they take seconds to minutes.
small=$(for n in $sizes; do [ "$n" -gt 10000 ] || echo "$n"; done | xargs)
[ -z "$small" ] || .venv-bench/bin/python benches/python/cvxpy_coupled.py "$dir" $small | tail -n +2
