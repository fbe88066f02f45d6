"""Training: the loop of Algorithm 1 for CAC, SAC and TD3, writing a run directory.

The run's configuration (`TrainConfig`, the presets) belongs to the run's contract and lives in
`cac_explain.runs.config` (no torch, so the command line and every reader can build it); it is
exported here too. The trainer's names are imported on first use (PEP 562).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from cac_explain.lazy import lazy_attributes
from cac_explain.runs.config import CAUSAL_PRIORS, PRESETS, TrainConfig, preset_config

_EXPORTS = {
    "evaluate": "evaluation",
    "Progress": "hooks",
    "TrainingHook": "hooks",
    "Trainer": "trainer",
    "TrainResult": "trainer",
    "episode_seed": "trainer",
}

if TYPE_CHECKING:
    from cac_explain.training.evaluation import evaluate
    from cac_explain.training.hooks import Progress, TrainingHook
    from cac_explain.training.trainer import Trainer, TrainResult, episode_seed


__getattr__ = lazy_attributes(__name__, _EXPORTS)

__all__ = [
    "CAUSAL_PRIORS",
    "PRESETS",
    "Progress",
    "TrainConfig",
    "TrainResult",
    "Trainer",
    "TrainingHook",
    "episode_seed",
    "evaluate",
    "preset_config",
]
