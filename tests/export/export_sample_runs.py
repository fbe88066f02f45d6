"""A small run with every record kind and planted stages, written straight through RunWriter."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from support.runs import HAMMER_STAGE_WEIGHTS, RunBuilder, staged_weights

OBSERVATIONS = ["hand x", "hand y", "hand z"]
INTERVAL = 5000
STAGE_LENGTHS = (6, 10, 8)
N_INTERVALS = sum(STAGE_LENGTHS)


def write_sample_run(path: Path, *, seed: int = 0, with_intervals: bool = False) -> Path:
    """`with_intervals`: each causal step also records 90% bootstrap intervals (half-width 0.05
    for the weights, 0.1 for the coefficients), as the trainer does."""
    rows = staged_weights(HAMMER_STAGE_WEIGHTS, STAGE_LENGTHS, noise=0.04, seed=seed)
    rows = rows / rows.mean(axis=1, keepdims=True)
    half_widths = (
        {"weights": 0.05, "action_coefficients": 0.1, "observation_coefficients": 0.1}
        if with_intervals
        else None
    )
    config = {"causal_interval": INTERVAL}
    with RunBuilder(path, config=config, seed=seed, observation_names=OBSERVATIONS) as run:
        for i, weights in enumerate(rows):
            step = (i + 1) * INTERVAL
            run.interval(
                step,
                weights,
                np.log(weights),
                [0.01 * i, -0.2, 0.0],
                half_widths=half_widths,
                method="directlingam",
                causal_order=[3, 0, 1, 2],
            )
            run.train(step, losses={"critic": 1.0 / (i + 1)}, alpha=0.1, entropy=-2.0)
            if i % 2 == 1:
                progress = i / (N_INTERVALS - 1)
                run.evaluation(
                    step,
                    mean_return=200.0 + 3000.0 * progress**2,
                    success_rate=round(progress**2, 3),
                    episode_lengths=[500, 500],
                    reward_components={"grasp_success": min(1.0, 1.5 * progress)},
                )
    return path
