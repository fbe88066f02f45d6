#!/usr/bin/env bash
# Ship the hammer study (scripts/hammer_study.sh) into checkpoints/hammer-study/: each run with
# policy-only fp16 checkpoints, one every 25k steps, and its README (scripts/ship_run.py; with
# PROVENANCE="..." a line on where the runs came from: the commit they trained from, continued
# or retrained), then the size of what is shipped. With STAGE_CHECKS=1, then the interventional
# check of every seed at every stage start, stored in the runs (cac-explain stage-checks: about
# an hour of rollouts for the whole study, so it runs once, when the last pair is shipped). With
# POSTHOC=1, the post hoc evaluations of every shipped checkpoint (cac-explain evaluate, 20
# episodes per protocol; about 18 min on two cores for 240 checkpoints of 500k-step runs), and
# the READMEs written again with them.
# Usage: [STAGE_CHECKS=1] [POSTHOC=1] [PROVENANCE=...] scripts/ship_study.sh [SWEEP_DIR]
#        [DEST_DIR] [RUN_GLOB]
#        (RUN_GLOB: e.g. "*-s0")
set -euo pipefail
cd "$(dirname "$0")/.."
sweep=${1:-sweeps/hammer-study}
dest=${2:-checkpoints/hammer-study}
pattern=${3:-*}
mkdir -p "$dest"
for run in "$sweep"/$pattern/; do
    [ -f "$run/run.json" ] || continue
    name=$(basename "$run")
    algo=$(.venv/bin/python -c 'import json, sys; print(json.load(open(sys.argv[1]))["algo"])' \
        "$run/run.json")
    seed=$(.venv/bin/python -c 'import json, sys; print(json.load(open(sys.argv[1]))["seed"])' \
        "$run/run.json")
    steps=$(.venv/bin/python -c \
        'import json, sys; print(json.load(open(sys.argv[1]))["config"]["total_steps"])' \
        "$run/run.json")
    command="cac-explain train metaworld/hammer-v3 --algo $algo --seed $seed --preset fast \
--bf16 --steps $steps --torch-threads 1 --resume --run $sweep/$name (scripts/hammer_study.sh: CAC and \
SAC of one seed side by side)"
    provenance=()
    [ -n "${PROVENANCE:-}" ] && provenance=(--provenance "$PROVENANCE")
    .venv/bin/python scripts/ship_run.py "$run" "$dest/$name" --command "$command" \
        --checkpoints $((steps / 25000)) "${provenance[@]}"
done
if [ "${POSTHOC:-0}" = 1 ]; then
    .venv/bin/cac-explain evaluate "$dest" --episodes 20 --workers 2 --no-progress
    for run in "$dest"/$pattern/; do
        [ -f "$run/README.md" ] && .venv/bin/python scripts/ship_run.py --refresh-readme "$run"
    done
fi
if [ "${STAGE_CHECKS:-0}" = 1 ]; then
    .venv/bin/cac-explain stage-checks "$dest"
fi
du -sh "$dest"
