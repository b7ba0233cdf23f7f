#!/usr/bin/env bash
# Weak and strong scaling of a sharded run (aimd-mpi) on 1 and 2 ranks: time per step (the
# slowest rank's), time a rank waits in the step's reduction, and the latency of the
# reduction alone, as a Markdown table (docs/scale-out.md). Medians over the steps of one run.
#   AGENTS=1000000 STEPS=200 RANKS="1 2" bash scripts/mpi_scaling.sh
# Needs MPI (scripts/mpi-deps.sh). One worker thread per rank.
set -euo pipefail
cd "$(dirname "$0")/.."
AGENTS=${AGENTS:-1000000}
STEPS=${STEPS:-200}
RANKS=${RANKS:-"1 2"}
bash scripts/mpi-deps.sh
cargo build --quiet --release -p aimd-mpi --features mpi
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_rmaps_base_oversubscribe=1
{
    for np in $RANKS; do
        mpirun -np "$np" target/release/aimd-mpi-bench "$AGENTS" "$STEPS"
    done
    for np in $RANKS; do
        mpirun -np "$np" target/release/aimd-mpi-bench "$AGENTS" "$STEPS" weak
    done
} | python3 -c '
import json, sys
rows = [json.loads(l) for l in sys.stdin if l.startswith("{")]
print("| scaling | ranks | agents | agents/rank | time/step (ms) | wait in reduction (us) | allreduce alone (us) | ns/agent-step | efficiency |")
print("|---|---|---|---|---|---|---|---|---|")
base = {}
for r in rows:
    kind = "weak" if r["weak"] else "strong"
    t = r["step_seconds"]
    base.setdefault(kind, (t, r["ranks"]))
    t1, p1 = base[kind]
    eff = t1 / t if kind == "weak" else t1 * p1 / (t * r["ranks"])
    print("| {} | {} | {:,} | {:,} | {:.2f} | {:.1f} | {:.2f} | {:.2f} | {:.0%} |".format(
        kind, r["ranks"], r["agents"], r["agents_per_rank"], t * 1e3, r["reduce_wait_seconds"] * 1e6,
        r["allreduce_latency_seconds"] * 1e6, r["ns_per_agent_step"], eff))
'
