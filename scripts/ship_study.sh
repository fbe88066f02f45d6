#!/usr/bin/env bash
# Ship the hammer study (scripts/hammer_study.sh) into checkpoints/hammer-study/: each run with
# policy-only fp16 checkpoints and its README (scripts/ship_run.py), then the interventional
# check of every seed at every stage start stored in the runs (cac-explain stage-checks), then
# the size of what is shipped (the issue allows 60 MB for the study in all).
# Usage: scripts/ship_study.sh [SWEEP_DIR] [DEST_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
sweep=${1:-sweeps/hammer-study}
dest=${2:-checkpoints/hammer-study}
command="scripts/hammer_study.sh (cac-explain sweep --tasks metaworld/hammer-v3 --algos cac,sac \
--preset fast --seeds 3 --steps 1000000 --out sweeps/hammer-study --cpus-per-trial 1)"
mkdir -p "$dest"
for run in "$sweep"/*/; do
    [ -f "$run/run.json" ] || continue
    .venv/bin/python scripts/ship_run.py "$run" "$dest/$(basename "$run")" --command "$command"
done
.venv/bin/cac-explain stage-checks "$dest"
du -sh "$dest"
