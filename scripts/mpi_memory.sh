#!/usr/bin/env bash
# Peak memory per rank of a sharded run (aimd-mpi) on 1 and 2 ranks, against aimd-cli in one
# process: the maximum resident set size of each process (GNU time, %M), for the paper's
# resources and tourist agents at AGENTS agents (capacities scaled by AGENTS / 60), the
# separable optimum on, a few steps of both runs, as a Markdown table (docs/scale-out.md).
# CHURN=1 makes agents 0 and AGENTS / 2 + 1 leave at step 1, so the optimum is re-solved for
# the participants (at the first record after it).
#   AGENTS=1000000 STEPS=20 RANKS="1 2" [CHURN=1] bash scripts/mpi_memory.sh [AIMD_MPI [AIMD_CLI]]
# The binaries default to target/release/aimd-mpi and target/release/aimd-cli (built here);
# give others (e.g. a build of an earlier commit) to compare. One worker thread per rank.
set -euo pipefail
cd "$(dirname "$0")/.."
AGENTS=${AGENTS:-1000000}
STEPS=${STEPS:-20}
RANKS=${RANKS:-"1 2"}
CHURN=${CHURN:-0}
MPI_BIN=${1:-}
CLI_BIN=${2:-}
if [ -z "$MPI_BIN" ]; then
    bash scripts/mpi-deps.sh
    cargo build --quiet --release -p aimd-mpi --features mpi -p aimd-cli
    MPI_BIN=target/release/aimd-mpi
    CLI_BIN=${CLI_BIN:-target/release/aimd-cli}
fi
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_rmaps_base_oversubscribe=1
export OMPI_MCA_mpi_yield_when_idle=1
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
python3 - "$AGENTS" "$CHURN" >"$work/scenario.toml" <<'EOF'
import re, sys
n, churn = int(sys.argv[1]), sys.argv[2] == "1"
text = open("scenarios/paper.toml").read()
text = text.replace("count = 60", f"count = {n}")
# Capacities scaled so that each agent's share is the paper's.
text = re.sub(r"capacity = (\d+)", lambda m: f"capacity = {int(m.group(1)) * n / 60!r}", text)
if churn:
    leave = f"population = {{ leave = [{{ step = 1, agents = [0, {n // 2 + 1}] }}] }}"
    text = text.replace('optimum = "auto"', f'optimum = "auto"\n{leave}')
    assert leave in text
print(text)
EOF
run() { # label, command...
    local label=$1
    shift
    /usr/bin/time -f "$label %M" -o "$work/$label.rss" "$@" >/dev/null 2>"$work/$label.err" || {
        cat "$work/$label.err" >&2
        exit 1
    }
}
echo "| process | ranks | agents | agents per rank (about) | peak RSS (MB) |"
echo "|---|---|---|---|---|"
if [ -n "$CLI_BIN" ]; then
    run cli "$CLI_BIN" run "$work/scenario.toml" --out "$work/cli" -q --steps "$STEPS" -j 1
    echo "| aimd-cli | - | $AGENTS | $AGENTS | $(awk '{printf "%.0f", $2 / 1024}' "$work/cli.rss") |"
fi
for np in $RANKS; do
    # Each rank under its own GNU time, named by its rank.
    mpirun -np "$np" sh -c 'exec /usr/bin/time -f "$OMPI_COMM_WORLD_RANK %M" -o "$0.rank$OMPI_COMM_WORLD_RANK" "$@"' \
        "$work/np$np" "$MPI_BIN" run "$work/scenario.toml" --out "$work/np$np" -q --steps "$STEPS" -j 1 \
        >/dev/null 2>"$work/np$np.err" || {
        cat "$work/np$np.err" >&2
        exit 1
    }
    for ((r = 0; r < np; r++)); do
        echo "| aimd-mpi rank $r | $np | $AGENTS | $((AGENTS / np)) | $(awk '{printf "%.0f", $2 / 1024}' "$work/np$np.rank$r") |"
    done
done
