"""A small run with every record kind and planted stages, written straight through RunWriter."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cac_explain.runs import RunWriter

ACTIONS = ["end-effector dx", "end-effector dy", "end-effector dz", "gripper effort"]
OBSERVATIONS = ["hand x", "hand y", "hand z"]
INTERVAL = 5000
STAGE_WEIGHTS = np.array([[0.8, 0.8, 0.7, 1.7], [1.3, 1.2, 0.9, 0.6], [0.7, 0.7, 0.8, 1.8]])
STAGE_LENGTHS = (6, 10, 8)
N_INTERVALS = sum(STAGE_LENGTHS)


def write_sample_run(path: Path, *, seed: int = 0, with_intervals: bool = False) -> Path:
    """`with_intervals`: each causal step also records 90% bootstrap intervals (half-width 0.05
    for the weights, 0.1 for the coefficients), as the trainer does."""
    rng = np.random.default_rng(seed)
    rows = np.vstack(
        [np.tile(w, (n, 1)) for w, n in zip(STAGE_WEIGHTS, STAGE_LENGTHS, strict=True)]
    )
    rows = rows + rng.normal(0.0, 0.04, rows.shape)
    rows = rows / rows.mean(axis=1, keepdims=True)
    writer = RunWriter.create(
        path,
        task_id="metaworld/hammer-v3",
        algo="cac",
        config={"causal_interval": INTERVAL},
        seed=seed,
        action_names=ACTIONS,
        observation_names=OBSERVATIONS,
    )
    with writer:
        for i, weights in enumerate(rows):
            step = (i + 1) * INTERVAL
            record = {
                "step": step,
                "weights": weights,
                "action_coefficients": np.log(weights),
                "observation_coefficients": [0.01 * i, -0.2, 0.0],
                "method": "directlingam",
                "causal_order": [3, 0, 1, 2],
            }
            if with_intervals:
                observations = np.array(record["observation_coefficients"])
                record.update(
                    ci_level=0.9,
                    n_resamples=40,
                    weights_lo=weights - 0.05,
                    weights_hi=weights + 0.05,
                    action_coefficients_lo=np.log(weights) - 0.1,
                    action_coefficients_hi=np.log(weights) + 0.1,
                    observation_coefficients_lo=observations - 0.1,
                    observation_coefficients_hi=observations + 0.1,
                )
            writer.append_timeline(record)
            writer.append_train(
                {"step": step, "losses": {"critic": 1.0 / (i + 1)}, "alpha": 0.1, "entropy": -2.0}
            )
            if i % 2 == 1:
                progress = i / (N_INTERVALS - 1)
                writer.append_eval(
                    {
                        "step": step,
                        "mean_return": 200.0 + 3000.0 * progress**2,
                        "success_rate": round(progress**2, 3),
                        "episode_lengths": [500, 500],
                        "reward_components": {"grasp_success": min(1.0, 1.5 * progress)},
                    }
                )
    return path
