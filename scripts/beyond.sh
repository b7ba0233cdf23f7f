#!/usr/bin/env bash
# Beyond the paper: regenerate docs/beyond/ (README.md, its figures, numbers.json, the
# controller study controller.md + controller.png and the moving-capacity study capacity.md +
# capacity.png + capacity.json) from this checkout.
# Needs only Rust (cargo) and Python 3 (>= 3.9) with venv; everything else is installed into
# .venv-beyond (kept between runs; delete it to start afresh; AIMD_BEYOND_VENV=DIR picks another).
#
#   bash scripts/beyond.sh [--no-controller] [--no-capacity] [--out DIR] [--seeds 1,2,3,4,5,6,7,8]
#
# --no-controller skips scripts/beyond_controller.py (about a minute), --no-capacity skips
# scripts/beyond_capacity.py (about a minute and a half); --out goes to every script, --seeds to
# scripts/beyond.py only.
set -euo pipefail
cd "$(dirname "$0")/.."

controller=1
capacity=1
args=()
ctl_args=()
while [ $# -gt 0 ]; do
    case "$1" in
        --no-controller) controller=0 ;;
        --no-capacity) capacity=0 ;;
        --out) args+=("$1" "$2"); ctl_args+=("$1" "$2"); shift ;;
        *) args+=("$1") ;;
    esac
    shift
done

venv="${AIMD_BEYOND_VENV:-.venv-beyond}"
if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
    "$venv/bin/python" -m pip install --quiet --upgrade pip
    "$venv/bin/python" -m pip install --quiet "./crates/aimd-py[plot]"
else
    # Rebuild the module from this checkout, so the figures are always of the code in it.
    "$venv/bin/python" -m pip install --quiet --force-reinstall --no-deps "./crates/aimd-py"
fi
if [ "$controller" = 1 ]; then
    # The controller page first: beyond.py quotes its takeaway.
    MPLBACKEND=Agg "$venv/bin/python" scripts/beyond_controller.py ${ctl_args[@]+"${ctl_args[@]}"}
fi
if [ "$capacity" = 1 ]; then
    MPLBACKEND=Agg "$venv/bin/python" scripts/beyond_capacity.py ${ctl_args[@]+"${ctl_args[@]}"}
fi
MPLBACKEND=Agg "$venv/bin/python" scripts/beyond.py ${args[@]+"${args[@]}"}
