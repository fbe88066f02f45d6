#!/usr/bin/env bash
# The hammer study: metaworld/hammer-v3, CAC and SAC, seeds 0, 1, 2, the fast preset (the ACE
# backbone at half width; one Meta-World configuration per seed, 10000 random steps with updates
# from one batch on), 500k env steps each. One seed pair at a time, CAC and SAC side by side,
# one torch thread each (the two cores).
#
# In bf16 (the preset's default), so only on a CPU with native bf16 (AMX or AVX512-BF16): the
# seeds of a study share their numerics, and elsewhere a bf16 request trains in fp32 (and a bf16
# run refuses to resume). A shipped pair counts only if it trained in bf16.
#
# A stop-anywhere job: run it again and it continues. A run with a resume state in
# sweeps/hammer-study/ resumes from it (resume states every 25k steps, so a stop loses at most
# 25k steps); a pair already shipped in checkpoints/hammer-study/ is skipped; a pair that
# reaches its budget is shipped there at once (scripts/ship_study.sh). Finished runs keep their
# resume states, so `cac-explain train --resume --run RUN --steps 1000000` continues one to 1M
# exactly as if it had been trained to 1M in one go.
# Usage: scripts/hammer_study.sh [STEPS] (default 500000)
set -euo pipefail
cd "$(dirname "$0")/.."
steps=${1:-500000}
sweep=sweeps/hammer-study
shipped=checkpoints/hammer-study
mkdir -p "$sweep"
if ! .venv/bin/python -c 'import sys, torch; from cac_explain.agents import native_bf16
sys.exit(not native_bf16(torch.device("cpu")))'; then
    echo "the hammer study trains in bf16, and this CPU has no native bf16 (AMX or" \
        "AVX512-BF16): run it on one that has" >&2
    exit 1
fi

# The step a run's newest train record reached (0 when it has none).
reached() {
    local records="$1/train.jsonl"
    [ -s "$records" ] || { echo 0; return; }
    tail -n 1 "$records" | .venv/bin/python -c 'import json, sys; print(json.load(sys.stdin)["step"])'
}

# Whether a run trained in bf16 (its run.json's agent.bf16, the precision as run).
trained_in_bf16() {
    .venv/bin/python -c 'import json, sys
sys.exit(not json.load(open(sys.argv[1]))["config"]["agent"]["bf16"])' "$1/run.json"
}

for seed in 0 1 2; do
    pair_shipped=1
    for algo in cac sac; do
        run="$shipped/hammer-v3-$algo-s$seed"
        if [ ! -f "$run/run.json" ] || [ "$(reached "$run")" -lt "$steps" ] \
            || ! trained_in_bf16 "$run"; then
            pair_shipped=0
        fi
    done
    if [ "$pair_shipped" = 1 ]; then
        echo "seed $seed: shipped in $shipped, skipped"
        continue
    fi
    pids=()
    for algo in cac sac; do
        run="$sweep/hammer-v3-$algo-s$seed"
        .venv/bin/cac-explain train metaworld/hammer-v3 --algo "$algo" --seed "$seed" \
            --preset fast --bf16 --steps "$steps" --torch-threads 1 --resume --no-progress \
            --run "$run" > "$sweep/hammer-v3-$algo-s$seed.log" 2>&1 &
        pids+=($!)
    done
    for pid in "${pids[@]}"; do wait "$pid"; done
    for algo in cac sac; do
        run="$sweep/hammer-v3-$algo-s$seed"
        if [ "$(reached "$run")" -lt "$steps" ]; then
            echo "seed $seed: $run stopped at step $(reached "$run"); run this again to resume" >&2
            exit 1
        fi
    done
    bash scripts/ship_study.sh "$sweep" "$shipped" "hammer-v3-*-s$seed"
done
