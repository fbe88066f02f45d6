"""Post hoc evaluations: every checkpoint of a run replayed under protocols that measure more than
the training-time evaluation does.

The training-time evaluation (`training.evaluation.evaluate`) plays the deterministic policy from
the evaluation reset seeds. Under a fixed task configuration (Meta-World's `fixed`, ACE's
protocol) every reset is the same episode, so an evaluation of ten episodes is one episode
repeated ten times: its success rate is 0 or 1 and says nothing about other configurations.
Two protocols here, each N episodes per checkpoint, recorded per episode:

- ``stochastic``: the policy's own sampling (a squashed Gaussian's draws; a deterministic TD3
  policy with its Gaussian exploration noise, `Run.exploration_noise`, clipped to [-1, 1]) on the
  run's own evaluation configuration, each episode with its own noise seed. How often the policy
  the run trained succeeds where it trained.
- ``held-out``: the deterministic policy on configurations the run never trained on. A task is
  built and reset with held-out seed k, ``HELD_OUT_SEED_BASE + k``, the same for every run (so
  runs of a study face the same configurations). Under Meta-World's `fixed` variation the seed
  draws the configuration when the task is built, and a run's own is drawn from its run seed,
  below ``HELD_OUT_SEED_BASE``. Elsewhere the seed seeds the reset, and a run's episode seeds
  (`envs.seeding.episode_seed`: ``seed * 1_000_003`` plus the episode, plus 2**30 for
  evaluations, modulo 2**31) stay below it for run seeds under 536 that play fewer than 1.8
  million training episodes. Whether the run learnt the task or its one configuration.

Results are stored in the run (`<run>/posthoc/<protocol>-<step>.json`, `runs.posthoc`), written
atomically, and read back as `Run.posthoc_evaluations`; a re-run skips the checkpoints already done
with at least as many episodes and the same settings.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np

from cac_explain.runs.posthoc import POSTHOC_VERSION, save_evaluation, stored_evaluation

if TYPE_CHECKING:
    from cac_explain.runs import Run

Job = TypeVar("Job")
PROTOCOLS = ("stochastic", "held-out")
PROTOCOL_CHOICES = (*PROTOCOLS, "all")
DEFAULT_EPISODES = 20
HELD_OUT_SEED_BASE = 2**29


def held_out_seed(episode: int) -> int:
    """The seed of held-out configuration ``episode`` (the same for every run)."""
    return HELD_OUT_SEED_BASE + episode


@dataclass(frozen=True)
class PosthocJob:
    """One checkpoint of one run under one protocol."""

    run_path: str
    step: int
    protocol: str
    episodes: int
    seed: int  # the noise seed of the stochastic protocol


def protocols_of(choice: str) -> tuple[str, ...]:
    if choice not in PROTOCOL_CHOICES:
        raise ValueError(f"protocol is one of {', '.join(PROTOCOL_CHOICES)}; not {choice!r}")
    return PROTOCOLS if choice == "all" else (choice,)


def _episode(task: Any, reset_seed: int, act: Callable[[np.ndarray], np.ndarray]):
    """(success or None, return, length) of one episode from ``reset(seed=reset_seed)``."""
    from cac_explain.envs import SUCCESS_KEY

    observation, _ = task.reset(seed=reset_seed)
    total, length, success, done = 0.0, 0, False, False
    while not done:
        observation, reward, terminated, truncated, info = task.step(act(observation))
        total += float(reward)
        length += 1
        success = success or bool(info.get(SUCCESS_KEY, False))
        done = terminated or truncated
    return (success if task.has_success else None), total, length


def evaluate_checkpoint(job: PosthocJob) -> dict[str, Any]:
    """Play ``job``'s episodes and return its record (what `save_evaluation` stores)."""
    import torch

    from cac_explain.envs import make
    from cac_explain.policy_replay import replay_checkpoint

    torch.set_num_threads(1)
    rows = []
    with replay_checkpoint(job.run_path, job.step) as replay:
        policy, run = replay.policy, replay.run
        deterministic_policy = policy.distribution == "deterministic"
        options = run.task_options(evaluation=True)
        if job.protocol == "stochastic":
            for episode in range(job.episodes):
                generator = torch.Generator().manual_seed(
                    int(np.random.SeedSequence([job.seed, job.step, episode]).generate_state(1)[0])
                )

                def act(observation: np.ndarray, generator=generator) -> np.ndarray:
                    if not deterministic_policy:
                        return policy.act(observation, deterministic=False, generator=generator)
                    action = policy.act(observation, deterministic=True)
                    noise = torch.randn(action.shape, generator=generator).numpy()
                    return np.clip(action + replay.exploration_noise * noise, -1.0, 1.0)

                reset = replay.reset_seed(episode)
                success, total, length = _episode(replay.task, reset, act)
                rows.append({"episode": episode, "seed": reset, "success": success,
                             "return": total, "length": length})  # fmt: skip
        else:

            def act(observation: np.ndarray) -> np.ndarray:
                return policy.act(observation, deterministic=True)

            for episode in range(job.episodes):
                seed = held_out_seed(episode)
                task = make(run.task_id, **{**options, "seed": seed})
                try:
                    success, total, length = _episode(task, seed, act)
                finally:
                    task.close()
                rows.append({"episode": episode, "seed": seed, "success": success,
                             "return": total, "length": length})  # fmt: skip
    return {
        "version": POSTHOC_VERSION,
        "protocol": job.protocol,
        "step": job.step,
        "settings": {"episodes": job.episodes, "seed": job.seed, "task_options": options},
        "episodes": rows,
    }


def _evaluate_and_save(job: PosthocJob) -> PosthocJob:
    save_evaluation(job.run_path, evaluate_checkpoint(job))
    return job


def plan_jobs(
    runs: Iterable[Run],
    *,
    protocols: Sequence[str] = PROTOCOLS,
    episodes: int = DEFAULT_EPISODES,
    steps: Sequence[int] | None = None,
    seed: int = 0,
) -> tuple[list[PosthocJob], int]:
    """The jobs still to do for every checkpoint of ``runs`` (those of ``steps`` only, where
    given) and protocol, and how many are already stored. A run without checkpoints at the
    steps asked for contributes none; a step no run has is an error."""
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    todo, done, matched = [], 0, set()
    for run in runs:
        available = [step for step, _ in run.checkpoints]
        chosen = available if steps is None else [s for s in available if s in set(steps)]
        matched.update(chosen)
        for step in chosen:
            for protocol in protocols:
                job = PosthocJob(str(run.path), step, protocol, episodes, seed)
                if stored_evaluation(run.path, protocol, step, episodes, seed) is None:
                    todo.append(job)
                else:
                    done += 1
    if steps is not None and set(steps) - matched:
        missing = ", ".join(str(s) for s in sorted(set(steps) - matched))
        raise ValueError(f"no run has a checkpoint at step {missing}")
    return todo, done


def run_jobs(
    jobs: Sequence[Job],
    *,
    workers: int = 1,
    progress: Callable[[Job], None] | None = None,
    work: Callable[[Job], Job] = _evaluate_and_save,
) -> None:
    """Do ``jobs`` with ``work`` (a module-level function that stores a job's result and returns
    the job: an evaluation by default, `term_fits.fit_and_save`), each stored as it finishes (a
    stop loses at most the ones in flight), on ``workers`` processes (each one torch thread)."""
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if workers == 1 or len(jobs) <= 1:
        for job in jobs:
            work(job)
            if progress is not None:
                progress(job)
        return
    import multiprocessing

    # Spawned, not forked: a forked child would inherit the parent's torch and MuJoCo state.
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
        for job in pool.map(work, jobs):
            if progress is not None:
                progress(job)
