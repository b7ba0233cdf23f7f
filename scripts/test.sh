#!/usr/bin/env bash
# Every test of the project, Rust then Python, from a clean checkout.
# Needs only Rust (cargo) and Python 3 (>= 3.9) with venv; everything else is installed here.
set -euo pipefail
cd "$(dirname "$0")/.."

echo "== Rust: unit, integration, end-to-end and doc tests"
cargo test --workspace --exclude aimd-py

echo "== aimd-mpi: runs sharded over MPI ranks (mpirun -np 1, 2, 3) against aimd-cli run"
if bash scripts/mpi-deps.sh; then
    # One test at a time: each starts up to 3 ranks.
    cargo test -p aimd-mpi --features mpi -- --test-threads=1
else
    echo "SKIPPED (no MPI): crates/aimd-mpi/tests/mpirun.rs: paper_scenario_is_bit_identical_on_1_2_3_ranks," \
        "churn_lossy_window_is_bit_identical_on_1_2_3_ranks, a_panicking_rank_aborts_the_job_naming_it," \
        "bad_input_on_one_rank_ends_the_job_naming_it, sigterm_writes_partial_results"
fi

echo "== Python: build the aimd module into a fresh virtual environment and run its tests"
cargo build -p aimd-cli --features live
rm -rf .venv-test
python3 -m venv .venv-test
.venv-test/bin/python -m pip install --quiet --upgrade pip
.venv-test/bin/python -m pip install --quiet "./crates/aimd-py[test,plot]"
AIMD_CLI="$PWD/target/debug/aimd-cli" .venv-test/bin/python -m pytest crates/aimd-py/tests

echo "== aimd-cli keygen / serve / agents: the live protocol over loopback UDP and through MQTT (features live, mqtt)"
if bash scripts/mqtt-deps.sh; then
    # Each MQTT test starts a Mosquitto of its own on a free loopback port.
    cargo test -p aimd-cli --features live,mqtt --test live --test live_faults --test live_meter --test mqtt
    cargo test -p aimd-live --features mqtt --lib
else
    echo "SKIPPED (no Mosquitto): crates/aimd-cli/tests/mqtt.rs: lockstep_through_the_broker_writes_the_files_of_aimd_cli_run," \
        "a_broker_restart_mid_run_is_not_taken_for_agents_leaving, a_broker_gone_for_good_stops_both_sides_naming_it_and_writes_no_results," \
        "frames_forged_by_another_client_of_the_broker_are_rejected_and_counted, tls_and_a_password_are_passed_through_to_the_broker"
    cargo test -p aimd-cli --features live --test live --test live_faults --test live_meter
fi
