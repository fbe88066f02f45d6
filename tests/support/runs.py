"""Run directories for tests: short real training runs (`short_config`), and runs written
straight through the real `RunWriter` with the records a test plants (`create_run`,
`RunBuilder`), so no test pays for training it does not need."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from cac_explain.agents import SACConfig, make_agent
from cac_explain.envs.metaworld import ACTION_NAMES, OBSERVATION_NAMES
from cac_explain.runs import RunWriter
from cac_explain.training import preset_config

RUN_STEPS = 400
HAMMER = "metaworld/hammer-v3"
# Meta-World's names as lists, as a run reads them back (`run.action_names`).
METAWORLD_ACTIONS = list(ACTION_NAMES)
METAWORLD_OBSERVATIONS = list(OBSERVATION_NAMES)
# Fig. 1's story: grasping first (gripper effort), then moving (end-effector), then torque again.
HAMMER_STAGE_WEIGHTS = np.array(
    [
        [0.8, 0.8, 0.7, 1.7],
        [1.3, 1.2, 0.9, 0.6],
        [0.7, 0.7, 0.8, 1.8],
    ]
)
# The hammer study the repository ships (scripts/hammer_study.sh, scripts/ship_study.sh).
SHIPPED_STUDY = Path(__file__).resolve().parents[2] / "checkpoints" / "hammer-study"


def shipped_run(algo: str, seed: int = 0) -> Path:
    """A shipped run of the hammer study (`make serve` opens these)."""
    return SHIPPED_STUDY / f"hammer-v3-{algo}-s{seed}"


def shipped_copy(algo: str, seed: int, dest: Path, *, term_fits: bool = True) -> Path:
    """A copy of a shipped run in `dest` (never the shipped run itself), without the rollouts a
    server may have rendered into it; `term_fits=False` leaves out its post hoc reward-term
    fits, for a test that makes its own."""
    import shutil

    skipped = ("rollouts",) if term_fits else ("rollouts", "terms-*.json")
    shutil.copytree(shipped_run(algo, seed), dest, ignore=shutil.ignore_patterns(*skipped))
    return dest


# The agent of the untrained policies `RunBuilder.policy` saves: small, so saving one is cheap.
SMALL_AGENT = SACConfig(hidden_sizes=(32, 32))


def short_config(total_steps: int = RUN_STEPS):
    return preset_config(
        "paper",
        task_id="metaworld/reach-v3",
        algo="cac",
        total_steps=total_steps,
        learning_starts=100,
        random_steps=100,
        causal_interval=100,
        causal_samples=100,
        eval_every=200,
        eval_episodes=1,
        checkpoint_every=200,
        train_log_every=100,
        agent={"hidden_sizes": [32, 32], "batch_size": 32},
    )


def create_run(
    path: str | os.PathLike[str],
    *,
    task_id: str = HAMMER,
    algo: str = "cac",
    seed: int = 0,
    config: Mapping[str, Any] | None = None,
    action_names: Sequence[str] = ACTION_NAMES,
    observation_names: Sequence[str] = OBSERVATION_NAMES,
    **options: Any,
) -> RunWriter:
    """`RunWriter.create` with a Meta-World hammer run's defaults; `options` are the writer's own
    (`keep_resume_states`, `sync_every_append`)."""
    return RunWriter.create(
        path,
        task_id=task_id,
        algo=algo,
        config=dict(config or {}),
        seed=seed,
        action_names=action_names,
        observation_names=observation_names,
        **options,
    )


class RunBuilder:
    """A run being written through the real `RunWriter` (`create_run`'s arguments), one record
    per call; closes the writer on `close()` or at the end of a ``with`` block."""

    def __init__(self, path: str | os.PathLike[str], **run: Any) -> None:
        self.path = Path(path)
        self.writer = create_run(self.path, **run)

    def interval(
        self,
        step: int,
        weights: Sequence[float] | np.ndarray,
        action_coefficients: Sequence[float] | np.ndarray | None = None,
        observation_coefficients: Sequence[float | None] | np.ndarray | None = None,
        *,
        half_widths: Mapping[str, float] | None = None,
        level: float = 0.9,
        n_resamples: int = 40,
        **fields: Any,
    ) -> None:
        """A causal interval's timeline record (coefficients left out when None). `half_widths`:
        field ("weights", "action_coefficients", ...) -> the half-width of a bootstrap interval
        around it, written as `FIELD_lo`/`FIELD_hi` with `ci_level` and `n_resamples`, as the
        trainer writes them."""
        record: dict[str, Any] = {"step": step, "weights": weights}
        if action_coefficients is not None:
            record["action_coefficients"] = action_coefficients
        if observation_coefficients is not None:
            record["observation_coefficients"] = observation_coefficients
        record.update(fields)
        if half_widths:
            record.update(ci_level=level, n_resamples=n_resamples)
            for name, half in half_widths.items():
                values = np.asarray(record[name], dtype=float)
                record[f"{name}_lo"], record[f"{name}_hi"] = values - half, values + half
        self.writer.append_timeline(record)

    def train(self, step: int, **fields: Any) -> None:
        self.writer.append_train({"step": step, **fields})

    def evaluation(self, step: int, **fields: Any) -> None:
        self.writer.append_eval({"step": step, **fields})

    def policy(self, step: int, tensors: Mapping[str, Any] | None = None, *, seed: int = 0) -> Path:
        """Save `tensors` as the policy at `step`; without them, a real untrained `SMALL_AGENT`
        policy of the run's algorithm and sizes (seeded by `seed`) that a rollout can load."""
        if tensors is not None:
            return self.writer.save_policy(step, tensors)
        writer = self.writer
        sizes = len(writer.observation_names), len(writer.action_names)
        agent = make_agent(writer.algo, *sizes, SMALL_AGENT, seed=seed)
        metadata = {"policy": agent.policy_config()}
        return writer.save_policy(step, agent.policy_state_dict(), metadata)

    def close(self) -> Path:
        self.writer.close()
        return self.path

    def __enter__(self) -> RunBuilder:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()


def staged_weights(
    stage_weights: np.ndarray, stage_lengths: Sequence[int], *, noise: float, seed: int
) -> np.ndarray:
    """One row of weights per interval: each stage's weights `length` times, plus normal noise."""
    rng = np.random.default_rng(seed)
    rows = np.vstack(
        [np.tile(w, (n, 1)) for w, n in zip(stage_weights, stage_lengths, strict=True)]
    )
    return rows + rng.normal(0.0, noise, rows.shape)


def staged_seed_run(
    path: str | os.PathLike[str],
    *,
    algo: str = "cac",
    seed: int = 0,
    lengths: Sequence[int] = (8, 14, 10),
    interval: int = 5000,
    policy_every: int | None = None,
) -> Path:
    """One seed of a hammer group: Fig. 1's three stages (`HAMMER_STAGE_WEIGHTS`, `lengths`
    intervals each) with noise of sd 0.05, an evaluation every second interval whose success
    rate and return climb with the run; with `policy_every`, an untrained policy checkpoint
    every that many intervals."""
    rows = staged_weights(HAMMER_STAGE_WEIGHTS, lengths, noise=0.05, seed=seed)
    with RunBuilder(path, algo=algo, seed=seed, config={"causal_interval": interval}) as run:
        for i, weights in enumerate(rows):
            run.interval((i + 1) * interval, weights)
            if i % 2 == 1:
                progress = i / (len(rows) - 1)
                run.evaluation(
                    (i + 1) * interval, mean_return=100 * progress, success_rate=progress
                )
            if policy_every is not None and i % policy_every == policy_every - 1:
                run.policy((i + 1) * interval, seed=seed * 1000 + i)
    return Path(path)


def checked_study(folder: str | os.PathLike[str], seeds: int = 2) -> dict[str, list[int]]:
    """`seeds` seeds of a staged hammer group (`staged_seed_run` with a checkpoint every second
    interval), each with a real interventional check stored at every stage start under the name
    `cac-explain stage-checks` gives it (its episodes cut to 5 steps, to keep tests short);
    returns run name -> the checkpoints checked."""
    from cac_explain.explain.groups import group_stages, seed_series
    from cac_explain.explain.intervention import intervention_check
    from cac_explain.explain.stage_checks import (
        STAGE_CHECK_EPISODES,
        StageCheckRun,
        save_check,
        stage_checkpoints,
    )
    from cac_explain.runs import open_run

    runs = [
        open_run(staged_seed_run(Path(folder) / f"hammer-cac-s{seed}", seed=seed, policy_every=2))
        for seed in range(seeds)
    ]
    stages = group_stages([seed_series(run) for run in runs], runs[0].action_names)
    checked = {}
    for run in runs:
        steps = [s for s in stage_checkpoints(StageCheckRun.of(run), stages) if s is not None]
        for step in steps:
            result = intervention_check(
                run, step, episodes=STAGE_CHECK_EPISODES, max_episode_steps=5
            )
            save_check(run.path, result)
        checked[run.path.name] = steps
    return checked


def tiny_pendulum_config(algo: str = "sac", total_steps: int = 300, **overrides: Any):
    """A real training config small enough for a test: gym/Pendulum-v1 (a task with no physics
    scene), the fast preset at 16 x 16, a causal interval every 100 steps, an evaluation and a
    checkpoint at the end."""
    from cac_explain.training import preset_config

    settings: dict[str, Any] = {
        "total_steps": total_steps, "learning_starts": 100, "random_steps": 100,
        "causal_interval": 100,
        "causal_samples": 100, "eval_every": total_steps, "eval_episodes": 1,
        "checkpoint_every": total_steps, "train_log_every": 100, "causal_bootstrap": 5,
        "agent": {"hidden_sizes": [16, 16], "batch_size": 16},
    }  # fmt: skip
    settings.update(overrides)
    return preset_config("fast", task_id="gym/Pendulum-v1", algo=algo, **settings)


def tiny_reacher_config(total_steps: int = 300, **overrides: Any):
    """A real training config on a task with reward terms: gym/Reacher-v5 (`dist` + `ctrl`,
    50-step episodes), the fast preset at 16 x 16, a causal step with 5 bootstrap resamples and
    a checkpoint every 100 steps, one evaluation at the end."""
    from cac_explain.training import preset_config

    settings: dict[str, Any] = {
        "total_steps": total_steps, "learning_starts": 100, "random_steps": 100,
        "causal_interval": 100, "causal_samples": 100, "causal_bootstrap": 5,
        "eval_every": total_steps, "eval_episodes": 1, "checkpoint_every": 100,
        "train_log_every": 100, "agent": {"hidden_sizes": [16, 16], "batch_size": 16},
    }  # fmt: skip
    settings.update(overrides)
    return preset_config("fast", task_id="gym/Reacher-v5", algo="cac", **settings)
