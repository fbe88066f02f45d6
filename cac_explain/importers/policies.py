"""What every importer of trained policies writes for one of them: its causal weights computed
post hoc on its own exploring transitions, its evaluation and its checkpoint, as the SB3 and the
CleanRL imports both do (the weights the same causal step a CAC run computes)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from cac_explain.agents import Policy
    from cac_explain.envs import RewardTerms, Task
    from cac_explain.runs import RunWriter
    from cac_explain.runs.config import TrainConfig


def record_policy(
    writer: RunWriter,
    policy: Policy,
    step: int,
    *,
    task: Task,
    eval_task: Task,
    settings: TrainConfig,
    samples: int,
    episodes: int,
    seed: int,
    exploration_noise: float,
    terms: RewardTerms | None,
) -> None:
    """Append `policy`'s timeline record (N_c = `samples` of its exploring transitions in `task`,
    fitted with `settings`' causal method, prior and bootstrap, and `terms` beside the total),
    its evaluation (`episodes` deterministic episodes in `eval_task` from the evaluation seeds)
    and its checkpoint, at `step`."""
    from cac_explain.causal.step import causal_step_record
    from cac_explain.envs.seeding import episode_seed
    from cac_explain.policy_replay import exploring_transitions
    from cac_explain.training.evaluation import evaluate

    played = exploring_transitions(
        policy, task, samples, seed=seed, step=step, exploration_noise=exploration_noise,
        terms=terms,
    )  # fmt: skip
    fields, _ = causal_step_record(
        played.observations, played.actions, played.rewards, task.observation_names,
        method=settings.causal_method, prior=settings.causal_prior,
        bootstrap=settings.causal_bootstrap, level=settings.causal_ci_level,
        random_state=[seed, step], terms=played.terms,
    )  # fmt: skip
    record: dict[str, Any] = {"step": step, "applied": False, **fields}
    writer.append_timeline(record)
    evaluation = evaluate(policy, eval_task, episodes, episode_seed(seed, 0, evaluation=True))
    writer.append_eval({"step": step, **evaluation})
    writer.save_policy(step, policy.state_dict(), {"policy": policy.config()})
