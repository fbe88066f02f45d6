"""A run's policy checkpoint set up to replay in the run's evaluation task, and a policy's
exploring transitions.

What the renderer's rollouts (`rendering.rollout.record_rollout`) and the interventional check
(`explain.intervention.intervention_check`) both start from: the checkpoint a step names, its
policy, the task built as the run's evaluation built it (`Run.task_options`) and the
reset seed of each evaluation episode, so both replay the episodes the run was evaluated on.
`exploring_transitions` plays a policy as it explores, for the causal weights computed post hoc
(the SB3 import, a checkpoint's reward-term fits).
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cac_explain.runs.errors import NoCheckpointError

if TYPE_CHECKING:
    from cac_explain.agents import Policy
    from cac_explain.envs.base import RewardTerms, Task
    from cac_explain.runs import Run


def checkpoint_step_of(run: Any, step: object) -> int:
    """`step` as an int when the run has a checkpoint there, else NoCheckpointError."""
    available = [s for s, _ in run.checkpoints]
    if isinstance(step, bool) or not isinstance(step, (int, np.integer)) or step not in available:
        raise NoCheckpointError(Path(run.path), step, available)
    return int(step)


@dataclass(frozen=True)
class CheckpointReplay:
    run: Run
    step: int  # the checkpoint's
    exploration_noise: float  # `Run.exploration_noise`: the unit of a deterministic policy's noise
    policy: Policy
    task: Task
    # How the checkpoint stores its weights ("float16" for a shipped run's): a replay of rounded
    # weights can play an episode other than the one the full-precision policy played.
    stored_dtype: str | None = None

    def reset_seed(self, episode: int) -> int:
        """The reset seed of the run's evaluation episode `episode` (0: the first of each)."""
        from cac_explain.envs.seeding import episode_seed

        return episode_seed(self.run.seed, episode, evaluation=True)


@contextmanager
def replay_checkpoint(
    run: Run | str | os.PathLike[str], step: object
) -> Iterator[CheckpointReplay]:
    """The checkpoint at `step` (NoCheckpointError, listing those there are, if none), loaded
    without unpickling, with its evaluation task, which is closed on exit."""
    from cac_explain.agents import Policy
    from cac_explain.envs import make
    from cac_explain.runs import open_run

    if not hasattr(run, "load_policy_tensors"):
        run = open_run(run)
    step = checkpoint_step_of(run, step)
    tensors, metadata = run.load_policy_tensors(step)
    stored = {str(t.dtype).removeprefix("torch.")
              for t in tensors.values() if t.is_floating_point()}  # fmt: skip
    policy = Policy.from_state_dict(tensors, metadata["policy"])
    noise = run.exploration_noise
    task = make(run.task_id, **run.task_options(evaluation=True))
    try:
        yield CheckpointReplay(
            run=run, step=step, exploration_noise=noise, policy=policy, task=task,
            stored_dtype="/".join(sorted(stored)) or None,
        )  # fmt: skip
    finally:
        task.close()


@dataclass(frozen=True)
class Transitions:
    """N transitions in order: observations (N, obs), actions (N, act), rewards (N,), and where
    terms were asked for each term's values (name -> (N,))."""

    observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    terms: dict[str, np.ndarray] | None


def exploring_transitions(
    policy: Policy,
    task: Task,
    samples: int,
    *,
    seed: int,
    step: int,
    exploration_noise: float,
    terms: RewardTerms | None = None,
) -> Transitions:
    """`samples` transitions of `policy` as it explores (a Gaussian policy's own draws; a
    deterministic one's action plus Gaussian noise of `exploration_noise` action units, clipped
    to [-1, 1]), episodes reset with the run's training episode seeds from `seed`, the noise
    seeded by (seed, step); with `terms`, each step's values of those reward terms."""
    import torch

    from cac_explain.envs.seeding import episode_seed

    generator = torch.Generator().manual_seed(
        int(np.random.SeedSequence([seed, step]).generate_state(1)[0])
    )
    rng = np.random.default_rng([seed, step])
    observations = np.empty((samples, task.observation_space.shape[0]), dtype=np.float32)
    actions = np.empty((samples, task.action_space.shape[0]), dtype=np.float32)
    rewards = np.empty(samples, dtype=np.float64)
    term_values = None if terms is None else np.empty((samples, len(terms.names)))
    episode = 0
    observation, _ = task.reset(seed=episode_seed(seed, episode))
    for t in range(samples):
        if policy.distribution == "deterministic":  # an actor without a spread: its noise
            action = policy.act(observation, deterministic=True)
            noise = rng.standard_normal(action.shape)
            action = np.clip(action + exploration_noise * noise, -1.0, 1.0)
        else:
            action = policy.act(observation, deterministic=False, generator=generator)
        next_observation, reward, terminated, truncated, info = task.step(action)
        observations[t], actions[t], rewards[t] = observation, action, reward
        if term_values is not None:
            term_values[t] = terms.values(info)
        observation = next_observation
        if terminated or truncated:
            episode += 1
            observation, _ = task.reset(seed=episode_seed(seed, episode))
    return Transitions(
        observations=observations,
        actions=actions,
        rewards=rewards,
        terms=None
        if term_values is None
        else {name: term_values[:, i] for i, name in enumerate(terms.names)},
    )
