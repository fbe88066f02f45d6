"""Runs with planted stages, written straight through RunWriter (no training)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from support.runs import HAMMER_STAGE_WEIGHTS, METAWORLD_ACTIONS, RunBuilder, staged_weights

INTERVAL = 5000
Z90 = 1.6448536269514722  # z of a 90% interval


def write_staged_run(
    path: Path,
    stage_weights: np.ndarray = HAMMER_STAGE_WEIGHTS,
    stage_lengths: Sequence[int] = (8, 14, 10),
    *,
    noise: float = 0.05,
    seed: int = 0,
    action_names: Sequence[str] = METAWORLD_ACTIONS,
    with_eval: bool = True,
    interval_sd: float | None = None,
    applied: bool | None = None,
) -> Path:
    """A run whose weights are piecewise constant plus noise; eval every other interval, with a
    success rate and a grasp signal that climb through the stages. `interval_sd`: each interval
    records a 90% bootstrap interval of that standard deviation around its weights. `applied`:
    what every causal step says of its weights (None: nothing, as an ACE import)."""
    rows = staged_weights(stage_weights, stage_lengths, noise=noise, seed=seed)
    half_widths = None if interval_sd is None else {"weights": Z90 * interval_sd}
    names = {"action_names": action_names, "observation_names": ["hand x", "hand y"]}
    with RunBuilder(path, config={"causal_interval": INTERVAL}, seed=seed, **names) as run:
        for i, weights in enumerate(rows):
            step = (i + 1) * INTERVAL
            coefficients = np.log(np.clip(weights, 1e-3, None))
            extra = {} if applied is None else {"applied": applied}
            run.interval(
                step, weights, coefficients, [0.1 * i, -0.2], half_widths=half_widths, **extra
            )
            if with_eval and i % 2 == 1:
                progress = i / (len(rows) - 1)
                run.evaluation(
                    step,
                    mean_return=100.0 + 4000.0 * progress**2,
                    success_rate=round(progress**2, 3),
                    episode_lengths=[500],
                    reward_components={"grasp_success": min(1.0, 2 * progress), "near_object": 0.5},
                )
    return path
