"""Transitions from uniformly random actions: the data of an untrained agent's first causal step."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Transitions:
    observations: np.ndarray  # (n, obs_dim) float32, the state the action was taken in
    actions: np.ndarray  # (n, action_dim) float32 in [-1, 1]
    rewards: np.ndarray  # (n,) float64
    observation_names: tuple[str, ...]
    action_names: tuple[str, ...]


def random_action_transitions(task_id: str, n_steps: int, seed: int = 0) -> Transitions:
    """Step `task_id` with uniform random actions for `n_steps`, resetting at episode ends."""
    from cac_explain.envs.registry import make

    task = make(task_id, seed=seed)
    rng = np.random.default_rng(seed)
    observations = np.empty((n_steps, task.observation_space.shape[0]), np.float32)
    actions = rng.uniform(-1.0, 1.0, (n_steps, task.action_space.shape[0])).astype(np.float32)
    rewards = np.empty(n_steps)
    try:
        observation, _ = task.reset()
        for t in range(n_steps):
            observations[t] = observation
            observation, rewards[t], terminated, truncated, _ = task.step(actions[t])
            if terminated or truncated:
                observation, _ = task.reset()
        return Transitions(
            observations, actions, rewards, task.observation_names, task.action_names
        )
    finally:
        task.close()
