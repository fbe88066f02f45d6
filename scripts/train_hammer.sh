#!/usr/bin/env bash
# The shipped hammer runs (issue 5): CAC and SAC, same seed, budget and networks, side by side,
# one torch thread each. Re-running the script resumes both from their newest checkpoints.
# Usage: scripts/train_hammer.sh [RUNS_DIR] [STEPS]
set -euo pipefail
cd "$(dirname "$0")/.."
runs=${1:-/work/hammer-runs}
steps=${2:-1000000}
mkdir -p "$runs"
for algo in cac sac; do
    run="$runs/hammer-v3-$algo-s0"
    nohup .venv/bin/cac-explain train metaworld/hammer-v3 --algo "$algo" --seed 0 --preset fast \
        --steps "$steps" --eval-every 10000 --eval-episodes 10 --checkpoint-every 10000 \
        --run "$run" --resume --no-progress >>"$runs/$algo.log" 2>&1 &
    echo "$algo: pid $! -> $run (log $runs/$algo.log)"
done
