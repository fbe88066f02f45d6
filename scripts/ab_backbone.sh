#!/usr/bin/env bash
# The backbone A/B on hammer (docs/training.md): {ACE's settings (fast), this project's earlier
# settings (pytorch-sac-fast)} x {CAC, SAC} x 3 seeds, 100k env steps each, two at a time.
# Re-run the same command to resume after a stop; then `cac-explain compare sweeps/ab-backbone`.
set -euo pipefail
cd "$(dirname "$0")/.."
exec .venv/bin/cac-explain sweep \
    --tasks metaworld/hammer-v3 --algos cac,sac --preset fast,pytorch-sac-fast \
    --seeds 3 --steps 100000 --out sweeps/ab-backbone --cpus-per-trial 1 "$@"
