"""The causal weights of a run's checkpoints as this project computes them beside the weights that
ACE's own estimator gives on the same transitions.

ACE's `utilis/causal_weight.py` `get_sa2r_weight` stacks [states, actions, reward] of its local
buffer, fits `DirectLiNGAM` from its bundled copy of causal-learn's lingam port
(`causallearnmain/causallearn/search/FCMBased/lingam/`, version 1.5.4, whose
`utils.predict_adaptive_lasso` returns the adaptive-lasso coefficients without an OLS refit) and
takes softmax(B[reward, actions]) * dim_A. This script rolls out N_c transitions with a
checkpoint's stochastic policy in the run's training task (no transitions are shipped), then
prints per checkpoint the weights of (a) the run's own causal step (its method and prior), (b)
ACE's estimator on the same matrix, and their largest absolute difference.

ACE's code is not part of this project: pass a checkout of ACE's repository.
Usage: python scripts/ace_estimator_check.py ACE_REPO RUN [RUN ...] [--steps 250000,500000]
       [--transitions 5000]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np


def rollout(run, step: int, transitions: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``transitions`` (observation, action, reward) of the stochastic policy at ``step`` in the
    run's training task, episodes reset with the run's training episode seeds."""
    import torch

    from cac_explain.agents import Policy
    from cac_explain.envs import make
    from cac_explain.envs.seeding import episode_seed

    tensors, metadata = run.load_policy_tensors(step)
    policy = Policy.from_state_dict(tensors, metadata["policy"])
    generator = torch.Generator().manual_seed(step)
    task = make(run.task_id, **run.task_options())
    observations, actions, rewards = [], [], []
    episode = 0
    try:
        observation, _ = task.reset(seed=episode_seed(run.seed, episode))
        while len(rewards) < transitions:
            action = policy.act(observation, deterministic=False, generator=generator)
            next_observation, reward, terminated, truncated, _ = task.step(action)
            observations.append(observation)
            actions.append(action)
            rewards.append(reward)
            observation = next_observation
            if terminated or truncated:
                episode += 1
                observation, _ = task.reset(seed=episode_seed(run.seed, episode))
    finally:
        task.close()
    return np.asarray(observations), np.asarray(actions), np.asarray(rewards)


def ace_weights(lingam, observations, actions, rewards) -> np.ndarray:
    """As ACE's `get_sa2r_weight` computes them (its softmax in numpy: the same numbers)."""
    import pandas as pd

    matrix = np.hstack([observations, actions, rewards.reshape(-1, 1)])
    model = lingam.DirectLiNGAM()
    model.fit(pd.DataFrame(matrix, columns=list(range(matrix.shape[1]))))
    row = model.adjacency_matrix_[
        -1, observations.shape[1] : observations.shape[1] + actions.shape[1]
    ]
    z = np.exp(row - row.max())
    return z / z.sum() * row.size


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("ace_repo", type=Path, help="a checkout of ACE's repository")
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--steps", default="250000,500000", help="comma-separated checkpoints")
    parser.add_argument("--transitions", type=int, default=5000, help="N_c")
    args = parser.parse_args()
    sys.path.insert(0, str(args.ace_repo))
    from causallearnmain.causallearn.search.FCMBased import lingam

    from cac_explain.causal.weights import ColumnLayout, causal_weights
    from cac_explain.runs import open_run

    steps = [int(s) for s in args.steps.split(",")]
    print(
        "| run | step | ours (method, prior) | ACE's estimator | max abs difference "
        "| seconds (ours, ACE's) |"
    )
    print("| --- | --- | --- | --- | --- | --- |")
    for path in args.runs:
        run = open_run(path)
        config = run.train_config
        for step in steps:
            observations, actions, rewards = rollout(run, step, args.transitions)
            layout = ColumnLayout(observations.shape[1], actions.shape[1])
            method = "ace" if config.causal_prior == "raw" else config.causal_method
            started = time.perf_counter()
            ours = causal_weights(
                layout.stack(observations, actions, rewards), layout, method=method,
                reward_as_sink=config.causal_prior == "sink",
            ).weights  # fmt: skip
            ours_seconds = time.perf_counter() - started
            started = time.perf_counter()
            theirs = ace_weights(lingam, observations, actions, rewards)
            ace_seconds = time.perf_counter() - started
            print(
                f"| {path.name} | {step} | {np.round(ours, 3).tolist()} ({method}, "
                f"{config.causal_prior}) | {np.round(theirs, 3).tolist()} | "
                f"{np.abs(ours - theirs).max():.3f} | {ours_seconds:.1f}, {ace_seconds:.1f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
