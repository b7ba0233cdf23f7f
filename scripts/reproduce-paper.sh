#!/usr/bin/env bash
# Reproduce the paper end to end: figures, Table 1 and the claims with verdicts in docs/paper/.
# Needs only Rust (cargo) and Python 3 (>= 3.9) with venv; everything else is installed into
# .venv-paper (kept between runs; delete it to start afresh).
#
#   bash scripts/reproduce-paper.sh [--out DIR] [--seeds 1,2,3,4,5]
set -euo pipefail
cd "$(dirname "$0")/.."

if [ ! -x .venv-paper/bin/python ]; then
    python3 -m venv .venv-paper
    .venv-paper/bin/python -m pip install --quiet --upgrade pip
    .venv-paper/bin/python -m pip install --quiet "./crates/aimd-py[plot]"
else
    # Rebuild the module from this checkout, so the figures are always of the code in it.
    .venv-paper/bin/python -m pip install --quiet --force-reinstall --no-deps "./crates/aimd-py"
fi
MPLBACKEND=Agg .venv-paper/bin/python scripts/reproduce_paper.py "$@"
