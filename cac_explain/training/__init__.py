"""Training: the loop of Algorithm 1 for CAC, SAC and TD3, writing a run directory.

`training.config` (the dataclass and the presets) imports no torch, so the command line can build
its options from it; the trainer's names are imported on first use (PEP 562).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from cac_explain.lazy import lazy_attributes
from cac_explain.training.config import (
    ALGOS,
    CAUSAL_PRIORS,
    PRESETS,
    TrainConfig,
    preset_config,
)

_EXPORTS = {
    "evaluate": "evaluation",
    "Progress": "trainer",
    "Trainer": "trainer",
    "TrainResult": "trainer",
    "episode_seed": "trainer",
}

if TYPE_CHECKING:
    from cac_explain.training.evaluation import evaluate
    from cac_explain.training.trainer import Progress, Trainer, TrainResult, episode_seed


__getattr__ = lazy_attributes(__name__, _EXPORTS)

__all__ = [
    "ALGOS",
    "CAUSAL_PRIORS",
    "PRESETS",
    "Progress",
    "TrainConfig",
    "TrainResult",
    "Trainer",
    "episode_seed",
    "evaluate",
    "preset_config",
]
