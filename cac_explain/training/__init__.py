"""Training: the loop of Algorithm 1 for CAC, SAC and TD3, writing a run directory."""

from cac_explain.training.config import ALGOS, CAUSAL_PRIORS, PRESETS, TrainConfig, preset_config
from cac_explain.training.evaluation import evaluate
from cac_explain.training.trainer import Progress, Trainer, TrainResult, episode_seed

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
