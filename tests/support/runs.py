"""Short real training runs for tests that need a run directory written by the trainer."""

from __future__ import annotations

from cac_explain.training import preset_config

RUN_STEPS = 400


def short_config(total_steps: int = RUN_STEPS):
    return preset_config(
        "paper",
        task_id="metaworld/reach-v3",
        algo="cac",
        total_steps=total_steps,
        learning_starts=100,
        causal_interval=100,
        causal_samples=100,
        eval_every=200,
        eval_episodes=1,
        checkpoint_every=200,
        train_log_every=100,
        agent={"hidden_sizes": [32, 32], "batch_size": 32},
    )
