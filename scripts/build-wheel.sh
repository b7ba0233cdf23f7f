#!/usr/bin/env bash
# A wheel of the Python package that installs on other Linux machines: manylinux2014
# (glibc 2.17 or newer, x86_64 or whatever this machine is), abi3 (CPython 3.9 and newer).
#
# maturin links the extension with zig (the `ziglang` package from PyPI) against glibc 2.17
# symbols, so the wheel does not depend on the glibc of the machine that builds it; maturin
# then audits the library and refuses the tag if a newer symbol slipped in. The wheel is
# installed into a fresh venv and imported, and its console script run, before the script
# says it is good. Needs only Rust and Python 3; installs maturin and ziglang into
# .venv-wheel. Takes several minutes on 2 cores (the `dist` profile: fat LTO, one codegen unit).
#
#   bash scripts/build-wheel.sh [OUT_DIR]      (default: dist)
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-dist}"
[ -x .venv-wheel/bin/python ] || python3 -m venv .venv-wheel
.venv-wheel/bin/python -m pip install --quiet "maturin>=1.9,<2" "ziglang>=0.11"
rm -f "$out"/aimd_alloc-*manylinux2014*.whl
PATH="$PWD/.venv-wheel/bin:$PATH" maturin build --profile dist --zig --compatibility manylinux2014 \
    -m crates/aimd-py/Cargo.toml --out "$out"
wheel=$(ls "$out"/aimd_alloc-*manylinux2014*.whl)

# The newest glibc symbol version the extension asks for, read from the wheel itself.
.venv-wheel/bin/python - "$wheel" <<'PY'
import re, sys, zipfile
with zipfile.ZipFile(sys.argv[1]) as z:
    so = next(n for n in z.namelist() if n.endswith(".so"))
    versions = {tuple(map(int, v.split(b"."))) for v in re.findall(rb"GLIBC_(\d+\.\d+(?:\.\d+)?)", z.read(so))}
newest = max(versions)
print(f"{sys.argv[1]}: newest glibc symbol version GLIBC_{'.'.join(map(str, newest))}")
if newest > (2, 17):
    sys.exit(f"the extension needs glibc {newest}, newer than manylinux2014's 2.17")
PY

# Installs and runs from the wheel alone, away from the checkout.
check=$(mktemp -d)
python3 -m venv "$check/venv"
"$check/venv/bin/python" -m pip install --quiet "$wheel"
(cd "$check" && "$check/venv/bin/python" -c '
import aimd
r = aimd.simulate(aimd.Scenario.paper(seed=1), "deterministic", steps=2000, optimum=None)
assert r.events.sum() > 0, r.events
print("import aimd from the wheel:", aimd.__version__, "events", list(r.events))
' && "$check/venv/bin/aimd" --version)
rm -rf "$check"
echo "wheel: $wheel"
