#!/usr/bin/env bash
# Every test of the project, Rust then Python, from a clean checkout.
# Needs only Rust (cargo) and Python 3 (>= 3.9) with venv; everything else is installed here.
set -euo pipefail
cd "$(dirname "$0")/.."

echo "== Rust: unit, integration, end-to-end and doc tests"
cargo test --workspace --exclude aimd-py

echo "== Python: build the aimd module into a fresh virtual environment and run its tests"
cargo build -p aimd-cli
rm -rf .venv-test
python3 -m venv .venv-test
.venv-test/bin/python -m pip install --quiet --upgrade pip
.venv-test/bin/python -m pip install --quiet "./crates/aimd-py[test,plot]"
AIMD_CLI="$PWD/target/debug/aimd-cli" .venv-test/bin/python -m pytest crates/aimd-py/tests
