"""Deterministic evaluation episodes: return, success rate and the task's reward components."""

from __future__ import annotations

from collections import defaultdict
from typing import Any

import numpy as np

from cac_explain.agents import Agent
from cac_explain.envs import REWARD_COMPONENTS_KEY, SUCCESS_KEY, Task


def evaluate(agent: Agent, task: Task, episodes: int, seed: int) -> dict[str, Any]:
    """Run `episodes` episodes with the deterministic policy.

    Episode k always starts from `reset(seed=seed + k)`, so every evaluation of a run faces the
    same k initial conditions and the curves compare like with like. An episode counts as a
    success when the success signal was on at any step (Meta-World's convention).
    """
    returns, lengths, successes = [], [], []
    component_sums: dict[str, float] = defaultdict(float)
    total_steps = 0
    for episode in range(episodes):
        observation, _ = task.reset(seed=seed + episode)
        episode_return, length, success, done = 0.0, 0, False, False
        while not done:
            action = agent.act(observation, deterministic=True)
            observation, reward, terminated, truncated, info = task.step(action)
            episode_return += reward
            length += 1
            success = success or bool(info.get(SUCCESS_KEY, False))
            for name, value in info.get(REWARD_COMPONENTS_KEY, {}).items():
                component_sums[name] += float(value)
            done = terminated or truncated
        returns.append(episode_return)
        lengths.append(length)
        successes.append(success)
        total_steps += length
    return {
        "mean_return": float(np.mean(returns)),
        "std_return": float(np.std(returns)),
        "returns": returns,
        "success_rate": float(np.mean(successes)) if task.has_success else None,
        "mean_episode_length": float(np.mean(lengths)),
        # Per-step means over all evaluation steps: what the task's progress signals looked like.
        "reward_components": {k: v / total_steps for k, v in component_sums.items()},
    }
