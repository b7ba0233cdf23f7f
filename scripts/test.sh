#!/usr/bin/env bash
# Every test of the project, Rust then Python, from a clean checkout.
# Needs only Rust (cargo) and Python 3 (>= 3.9) with venv; everything else is installed here.
#
# Everything is built with one profile, `tests` (Cargo.toml: the dev profile with the engine,
# the solver and the cryptography optimised), in three dependency graphs, each compiled once: every
# Rust test of the workspace in one `cargo test` with one feature set (the aimd-cli binary
# the Python tests call is built there too); the Python module (maturin builds its own
# package, whose dependencies resolve other features for shared crates, so cargo compiles
# them apart); and aimd-cli with its default features, as a newcomer builds it.
set -euo pipefail
cd "$(dirname "$0")/.."

PROFILE=tests
FEATURES="aimd-cli/live,aimd-cli/mqtt,aimd-cli/parquet"
started=$SECONDS
phase() { printf '\n== [%dm%02ds] %s\n' $(((SECONDS - started) / 60)) $(((SECONDS - started) % 60)) "$*"; }

phase "Layout: no module cycles, no file over 800 lines, no issue numbers"
python3 scripts/check_layout.py

phase "System packages: Open MPI and libclang (aimd-mpi), Mosquitto and openssl (MQTT tests)"
mpi=1
bash scripts/mpi-deps.sh || mpi=0
mqtt=1
bash scripts/mqtt-deps.sh || mqtt=0
if [ "$mqtt" = 0 ]; then
    # Without a broker the MQTT tests cannot run; everything else still does.
    FEATURES="aimd-cli/live,aimd-cli/parquet"
fi

if [ "$mpi" = 1 ]; then
    # aimd-mpi's tests run sharded jobs (mpirun -np 1, 2, 3), one at a time.
    FEATURES="$FEATURES,aimd-mpi/mpi"
fi

phase "Rust: unit, integration, end-to-end and doc tests (features $FEATURES)"
# One invocation for every crate but the Python module's, so that one feature set is
# resolved and every crate is compiled once (a second `cargo test -p` would resolve other
# features for shared dependencies and rebuild most of them).
cargo test --profile "$PROFILE" --workspace --exclude aimd-py --features "$FEATURES"
if [ "$mqtt" = 0 ]; then
    echo "SKIPPED (no Mosquitto): crates/aimd-cli/tests/mqtt.rs and aimd-live's MQTT unit tests"
fi
if [ "$mpi" = 0 ]; then
    echo "SKIPPED (no MPI): crates/aimd-mpi/tests/mpirun.rs"
fi

phase "Python: the aimd module into a fresh virtual environment, then its tests"
# The aimd-cli the Python tests call is the one the Rust tests built (target/tests/aimd-cli).
rm -rf .venv-test
python3 -m venv .venv-test
.venv-test/bin/python -m pip install --quiet --upgrade pip
# maturin builds the module with the same profile (no fat-LTO release build here).
MATURIN_PEP517_ARGS="--profile $PROFILE" \
    .venv-test/bin/python -m pip install --quiet "./crates/aimd-py[test,plot]"
AIMD_CLI="$PWD/target/$PROFILE/aimd-cli" .venv-test/bin/python -m pytest crates/aimd-py/tests

phase "aimd-cli with its default features (no parquet, no live protocol), as a newcomer builds it"
cargo test --profile "$PROFILE" -p aimd-cli --test cli_formats

phase "done"
