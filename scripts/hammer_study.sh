#!/usr/bin/env bash
# The hammer study (issue: CAC vs SAC over seeds): metaworld/hammer-v3, CAC and SAC, seeds 0-2,
# the fast preset (the ACE backbone at half width), 1M env steps each (the paper's budget; at
# least 600k are needed for the study), two trials at a time, one torch thread each.
# Re-run the same command to resume after a stop; then `cac-explain compare sweeps/hammer-study`.
set -euo pipefail
cd "$(dirname "$0")/.."
exec .venv/bin/cac-explain sweep \
    --tasks metaworld/hammer-v3 --algos cac,sac --preset fast \
    --seeds 3 --steps 1000000 --out sweeps/hammer-study --cpus-per-trial 1 "$@"
