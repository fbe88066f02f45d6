"""A run's policy checkpoint set up to replay in the run's evaluation task.

What the renderer's rollouts (`rendering.rollout.record_rollout`) and the interventional check
(`explain.intervention.intervention_check`) both start from: the checkpoint a step names, its
policy, the task built as the run's evaluation built it (`Run.task_options`) and the
reset seed of each evaluation episode, so both replay the episodes the run was evaluated on.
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
    from cac_explain.envs.base import Task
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
    policy = Policy.from_state_dict(tensors, metadata["policy"])
    noise = run.exploration_noise
    task = make(run.task_id, **run.task_options(evaluation=True))
    try:
        yield CheckpointReplay(
            run=run, step=step, exploration_noise=noise, policy=policy, task=task
        )
    finally:
        task.close()
