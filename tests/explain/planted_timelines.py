"""Runs with planted stages, written straight through RunWriter (no training)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from cac_explain.runs import RunWriter

HAMMER_ACTIONS = ["end-effector dx", "end-effector dy", "end-effector dz", "gripper effort"]
INTERVAL = 5000

# Fig. 1's story: grasping first (gripper effort), then moving (end-effector), then torque again.
HAMMER_STAGE_WEIGHTS = np.array(
    [
        [0.8, 0.8, 0.7, 1.7],
        [1.3, 1.2, 0.9, 0.6],
        [0.7, 0.7, 0.8, 1.8],
    ]
)


def write_staged_run(
    path: Path,
    stage_weights: np.ndarray = HAMMER_STAGE_WEIGHTS,
    stage_lengths: Sequence[int] = (8, 14, 10),
    *,
    noise: float = 0.05,
    seed: int = 0,
    action_names: Sequence[str] = HAMMER_ACTIONS,
    with_eval: bool = True,
    interval_sd: float | None = None,
) -> Path:
    """A run whose weights are piecewise constant plus noise; eval every other interval, with a
    success rate and a grasp signal that climb through the stages. `interval_sd`: each interval
    records a 90% bootstrap interval of that standard deviation around its weights."""
    rng = np.random.default_rng(seed)
    rows = np.vstack(
        [np.tile(w, (n, 1)) for w, n in zip(stage_weights, stage_lengths, strict=True)]
    )
    rows = rows + rng.normal(0.0, noise, rows.shape)
    writer = RunWriter.create(
        path,
        task_id="metaworld/hammer-v3",
        algo="cac",
        config={"causal_interval": INTERVAL},
        seed=seed,
        action_names=action_names,
        observation_names=["hand x", "hand y"],
    )
    with writer:
        total = len(rows)
        for i, weights in enumerate(rows):
            step = (i + 1) * INTERVAL
            record = {
                "step": step,
                "weights": weights.tolist(),
                "action_coefficients": (np.log(np.clip(weights, 1e-3, None))).tolist(),
                "observation_coefficients": [0.1 * i, -0.2],
            }
            if interval_sd is not None:
                half = 1.6448536269514722 * interval_sd  # z of a 90% interval
                record.update(
                    ci_level=0.9,
                    n_resamples=40,
                    weights_lo=(weights - half).tolist(),
                    weights_hi=(weights + half).tolist(),
                )
            writer.append_timeline(record)
            if with_eval and i % 2 == 1:
                progress = i / (total - 1)
                writer.append_eval(
                    {
                        "step": step,
                        "mean_return": 100.0 + 4000.0 * progress**2,
                        "success_rate": round(progress**2, 3),
                        "episode_lengths": [500],
                        "reward_components": {
                            "grasp_success": min(1.0, 2 * progress),
                            "near_object": 0.5,
                        },
                    }
                )
    return path
