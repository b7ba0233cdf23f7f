#!/usr/bin/env bash
# Every test of the project, Rust then Python, from a clean checkout.
# Needs only Rust (cargo) and Python 3 (>= 3.9) with venv; everything else is installed here.
#
# Everything is built once, with the `tests` profile (Cargo.toml: the dev profile with the
# engine and the dependencies optimised) and one set of features: the Rust tests, the
# aimd-cli binary the Python tests call and the Python module all share the same compiled
# crates. Only the check of the default feature set (what `cargo run --release -p aimd-cli`
# builds for a newcomer) builds aimd-cli a second time.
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

phase "Rust: unit, integration, end-to-end and doc tests (features $FEATURES)"
cargo test --profile "$PROFILE" --workspace --exclude aimd-py --exclude aimd-mpi --features "$FEATURES"
if [ "$mqtt" = 0 ]; then
    echo "SKIPPED (no Mosquitto): crates/aimd-cli/tests/mqtt.rs and aimd-live's MQTT unit tests"
fi

phase "aimd-mpi: runs sharded over MPI ranks (mpirun -np 1, 2, 3) against aimd-cli run"
if [ "$mpi" = 1 ]; then
    # One test at a time: each starts up to 3 ranks.
    cargo test --profile "$PROFILE" -p aimd-mpi --features "mpi,$FEATURES" -- --test-threads=1
else
    echo "SKIPPED (no MPI): crates/aimd-mpi/tests/mpirun.rs"
fi

phase "aimd-cli with its default features (no parquet, no live protocol)"
cargo test --profile "$PROFILE" -p aimd-cli --test cli_formats

phase "Python: the aimd module into a fresh virtual environment, then its tests"
# The aimd-cli the Python tests call, with the features of the Rust tests: already built.
cargo build --profile "$PROFILE" -p aimd-cli --features "$FEATURES"
rm -rf .venv-test
python3 -m venv .venv-test
.venv-test/bin/python -m pip install --quiet --upgrade pip
# maturin builds the module with the same profile, reusing the crates built above.
MATURIN_PEP517_ARGS="--profile $PROFILE" \
    .venv-test/bin/python -m pip install --quiet "./crates/aimd-py[test,plot]"
AIMD_CLI="$PWD/target/$PROFILE/aimd-cli" .venv-test/bin/python -m pytest crates/aimd-py/tests

phase "done"
