"""Post hoc reward-term fits: for any run's checkpoints (trained here before the terms were
recorded, or imported), the causal weights of the total reward and of each reward term on
transitions rolled out from the checkpoint's own policy.

A run trained on a task that declares its reward terms fits them at every causal step, on D_c
(`causal.terms`, docs/causal.md). A run without those fits gets them here, for each checkpoint:
N_c transitions of the checkpoint's policy as it explores (`policy_replay.exploring_transitions`:
its own Gaussian draws, a deterministic policy with its exploration noise; the run's training
task and episode seeds), fitted by the same causal step the trainer runs (`causal_step_record`
with the run's method, prior, bootstrap and level, the preset's for an import), with the terms
the task declares (`envs.RewardTerms`). The policy is the checkpoint's, not the mixture of
policies whose transitions a training-time D_c holds, so a post hoc fit says what that policy's
own exploration shows; `Run.term_weights` keeps the two apart by its `source` column.

Results are stored in the run (`<run>/posthoc/terms-<step>.json`, `runs.posthoc`), atomically;
a re-run skips the checkpoints already fitted with the same settings.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from cac_explain.runs.posthoc import (
    POSTHOC_VERSION,
    TERM_FITS,
    save_evaluation,
    stored_term_fit,
)

if TYPE_CHECKING:
    from cac_explain.runs import Run


@dataclass(frozen=True)
class TermFitJob:
    """One checkpoint of one run, fitted on `samples` transitions with the causal step's
    settings."""

    run_path: str
    step: int
    samples: int
    seed: int
    method: str
    prior: str
    bootstrap: int
    level: float

    def settings(self, task_options: dict[str, Any]) -> dict[str, Any]:
        return {
            "samples": self.samples, "seed": self.seed, "method": self.method,
            "prior": self.prior, "bootstrap": self.bootstrap, "level": self.level,
            "task_options": task_options,
        }  # fmt: skip


def causal_settings(run: Run) -> dict[str, Any]:
    """The run's causal step settings (N_c, method, prior, bootstrap, level): its training
    config's, an import's recorded ones, the paper preset's where it recorded none."""
    from cac_explain.runs.config import preset_config

    contract, paper = run.contract, preset_config("paper", task_id=run.task_id)
    names = ("causal_samples", "causal_method", "causal_prior", "causal_bootstrap",
             "causal_ci_level")  # fmt: skip
    values = {name: getattr(contract, name, None) for name in names}
    return {name: getattr(paper, name) if v is None else v for name, v in values.items()}


def plan_term_fits(
    runs: Iterable[Run],
    *,
    steps: Sequence[int] | None = None,
    samples: int | None = None,
    seed: int = 0,
) -> tuple[list[TermFitJob], int]:
    """The fits still to do for every checkpoint of ``runs`` (those of ``steps`` only, where
    given) whose task declares reward terms, and how many are stored already. ``samples``
    replaces the run's N_c. A run whose task declares no terms contributes none; a step no run
    has is an error."""
    from cac_explain.causal.terms import check_term_settings
    from cac_explain.envs import make

    if samples is not None and samples < 2:
        raise ValueError(f"samples must be >= 2, got {samples}")
    todo, done, matched = [], 0, set()
    for run in runs:
        available = [step for step, _ in run.checkpoints]
        if not available:  # no policy to roll out (an ACE csv)
            continue
        settings = causal_settings(run)
        check_term_settings(settings["causal_method"], settings["causal_prior"])
        options = run.task_options()
        task = make(run.task_id, **options)
        try:
            declared = task.reward_terms
        finally:
            task.close()
        if declared is None:
            continue
        chosen = available if steps is None else [s for s in available if s in set(steps)]
        matched.update(chosen)
        for step in chosen:
            job = TermFitJob(
                str(run.path), step, samples or settings["causal_samples"], seed,
                settings["causal_method"], settings["causal_prior"],
                settings["causal_bootstrap"], settings["causal_ci_level"],
            )  # fmt: skip
            if stored_term_fit(run.path, step, job.settings(options)) is None:
                todo.append(job)
            else:
                done += 1
    if steps is not None and set(steps) - matched:
        missing = ", ".join(str(s) for s in sorted(set(steps) - matched))
        raise ValueError(f"no run with declared reward terms has a checkpoint at step {missing}")
    return todo, done


def fit_checkpoint(job: TermFitJob) -> dict[str, Any]:
    """Roll out ``job``'s transitions and fit them; the record `save_evaluation` stores."""
    import torch

    from cac_explain.agents import Policy
    from cac_explain.causal.step import causal_step_record
    from cac_explain.envs import make
    from cac_explain.policy_replay import checkpoint_step_of, exploring_transitions
    from cac_explain.runs import open_run

    torch.set_num_threads(1)
    run = open_run(job.run_path)
    step = checkpoint_step_of(run, job.step)
    tensors, metadata = run.load_policy_tensors(step)
    policy = Policy.from_state_dict(tensors, metadata["policy"])
    options = run.task_options()
    task = make(run.task_id, **options)
    try:
        declared = task.reward_terms
        if declared is None:
            raise ValueError(f"{run.task_id} declares no reward terms")
        played = exploring_transitions(
            policy, task, job.samples, seed=job.seed, step=step,
            exploration_noise=run.exploration_noise, terms=declared,
        )  # fmt: skip
        fit, _ = causal_step_record(
            played.observations, played.actions, played.rewards, task.observation_names,
            method=job.method, prior=job.prior, bootstrap=job.bootstrap, level=job.level,
            random_state=[job.seed, step], terms=played.terms,
        )  # fmt: skip
    finally:
        task.close()
    return {
        "version": POSTHOC_VERSION,
        "protocol": TERM_FITS,
        "step": step,
        "settings": job.settings(options),
        "reward_terms": declared.to_record(),
        "fit": fit,
    }


def fit_and_save(job: TermFitJob) -> TermFitJob:
    """`fit_checkpoint`, stored in the run (a `posthoc.run_jobs` work function)."""
    save_evaluation(job.run_path, fit_checkpoint(job))
    return job
