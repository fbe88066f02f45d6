"""An interventional check of the causal weights: does perturbing an action dimension matter?

The weights B_{a->r|s} come from a causal model fitted to observational data. This check asks the
task itself: for a policy checkpoint, run episodes with the policy's deterministic action (the
evaluation policy) and, for each action dimension d in turn, the same episodes with only
dimension d perturbed, then measure how much the return and the per-step reward change.

* **Perturbation at the policy's own scale.** The SAC/CAC head is a Gaussian in pre-tanh space
  with mean m(s) and std sigma(s). The perturbed action is
  ``a_d = tanh(m_d(s) + noise_scale * sigma_d(s) * eps_t)``, the other dimensions stay
  ``tanh(m(s))``: with ``noise_scale=1`` dimension d explores exactly as the stochastic policy
  does there (an imported PPO policy's clipped Gaussian: clipping in place of tanh). A
  deterministic (TD3) head has no sigma; its own exploration noise (the run's
  `exploration_noise`, in action units) is used: ``a_d = clip(a_d + noise_scale * noise * eps_t)``.
* **Common random numbers.** Episode k starts from the run's k-th evaluation seed in every
  variant, and ``eps_t`` of episode k is the same sequence for every dimension (drawn from
  ``(seed, k)``), so the differences are paired by episode and a zero noise scale gives
  exactly the unperturbed episodes.
* **Effects and intervals.** Per episode, the change in return ``R_d - R`` and in mean reward per
  step; their means over episodes with percentile bootstrap intervals (the same resampled
  episodes for every dimension).
* **Against the weights.** The weights are the timeline record nearest to and not after the
  checkpoint's step (the stage the checkpoint was trained in); the agreement is Spearman's rank
  correlation between the weights and ``|effect on return|``, with an exact permutation p-value
  for up to 8 dimensions (with 4 dimensions the smallest possible two-sided p is 1/12).
"""

from __future__ import annotations

import itertools
import math
import os
import time
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Annotated, Any

import numpy as np
from pydantic import BeforeValidator, Field

from cac_explain.explain.schema import ExplainResult

if TYPE_CHECKING:
    from cac_explain.runs import Run

_EXACT_PERMUTATION_LIMIT = 8  # 8! = 40,320 rank permutations


def _none_if_not_finite(value: Any) -> Any:
    # Anything but a float is left to the float check, which refuses what is not a number.
    return None if isinstance(value, float) and not math.isfinite(value) else value


# A measured number, None where it is not finite (a policy or simulation gone to NaN): JSON has
# no NaN, so a result read back from its record equals it, and the checks stored before this
# model, which wrote None for every non-finite number, still load.
Measure = Annotated[float | None, BeforeValidator(_none_if_not_finite)]
Interval = tuple[Measure, Measure]


class InterventionSettings(ExplainResult):
    """How a check was run."""

    episodes: int = Field(description="episodes, each run unperturbed and once per dimension")
    noise_scale: float = Field(description="the perturbation in units of the policy's own std")
    seed: int = Field(description="seed of the perturbation noise and of the bootstrap")
    max_episode_steps: int = Field(description="the episodes' cut (the task's limit if none asked)")
    bootstrap_resamples: int
    confidence: float = Field(description="the level of the bootstrap intervals")
    perturbation: str = Field(
        description="what the noise is scaled by: the policy's std ('tanh_gaussian_std', "
        "'clipped_gaussian_std') or a deterministic head's 'exploration_noise=...'"
    )
    reset_seeds: str = Field(description="where the episodes start")


class InterventionResult(ExplainResult):
    """The outcome of `intervention_check`. Lists are indexed by action dimension (A, in
    ``action_names`` order), then by episode (K); ``np.asarray`` makes arrays of them.

    It holds no path: a check stored in a run belongs to the folder it is in (a run can move),
    and the API names runs by id."""

    task_id: str
    step: int = Field(description="the checkpoint checked")
    action_names: list[str]
    timeline_step: int | None = Field(
        description="the timeline record the weights come from (null: none at or before step)"
    )
    weights: list[Measure] | None = Field(description="(A,) that record's weights")
    action_coefficients: list[Measure] | None = Field(
        description="(A,) that record's reward row B_{a->r|s}"
    )
    weights_applied: bool | None = Field(
        description="whether training used the weights (CAC) or only recorded them (SAC, TD3)"
    )
    baseline_returns: list[Measure] = Field(description="(K,) return of each unperturbed episode")
    perturbed_returns: list[list[Measure]] = Field(
        description="(A, K) return of each episode with that dimension perturbed"
    )
    baseline_mean_rewards: list[Measure] = Field(description="(K,) reward per step, unperturbed")
    perturbed_mean_rewards: list[list[Measure]] = Field(description="(A, K) reward per step")
    return_effects: list[Measure] = Field(description="(A,) mean over episodes of R_d - R")
    return_ci: list[Interval] = Field(description="(A,) bootstrap interval of each return effect")
    reward_effects: list[Measure] = Field(
        description="(A,) mean over episodes of the change in reward per step"
    )
    reward_ci: list[Interval] = Field(description="(A,) bootstrap interval of each reward effect")
    action_shift: list[Measure] = Field(
        description="(A,) mean |perturbed - unperturbed action| per step, in action units"
    )
    spearman_rho: Measure = Field(
        description="Spearman rho, weights vs |return_effects| (null: no weights, or either "
        "constant, where no rank correlation exists)"
    )
    spearman_p: Measure = Field(
        description="its two-sided p-value: exact up to 8 dimensions, the t approximation above"
    )
    settings: InterventionSettings
    seconds: float = Field(description="how long the check took")


def intervention_check(
    run: str | os.PathLike[str] | Run,
    step: int,
    *,
    episodes: int = 10,
    noise_scale: float = 1.0,
    seed: int = 0,
    max_episode_steps: int | None = None,
    bootstrap_resamples: int = 2000,
    confidence: float = 0.95,
    progress: Callable[[int, int], None] | None = None,
) -> InterventionResult:
    """Perturb one action dimension at a time in rollouts of the policy saved at `step`.
    `progress(done, total)` is told after every rollout (total: episodes x (1 + dims)).

    `step` must be a checkpoint step of the run (NoCheckpointError, listing the available ones,
    otherwise). Each of the `episodes` episodes is run once unperturbed and once per action
    dimension; `max_episode_steps` cuts them short (default: the task's limit).
    """
    from cac_explain.causal.direct_lingam import torch_threads
    from cac_explain.compare.aggregates import bootstrap_band
    from cac_explain.policy_replay import replay_checkpoint

    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    if not (noise_scale >= 0 and math.isfinite(noise_scale)):
        raise ValueError(f"noise_scale must be a finite number >= 0, got {noise_scale}")
    if max_episode_steps is not None and max_episode_steps < 1:
        raise ValueError(f"max_episode_steps must be >= 1, got {max_episode_steps}")
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must lie in (0, 1), got {confidence}")
    started = time.perf_counter()
    with replay_checkpoint(run, step) as replay:
        run, step, policy, task = replay.run, replay.step, replay.policy, replay.task
        exploration_noise = replay.exploration_noise
        limit = max_episode_steps or task.max_episode_steps
        if limit is None:
            raise ValueError(f"{run.task_id} has no episode limit; pass max_episode_steps")
        n_actions = len(task.action_names)
        returns = np.empty((n_actions + 1, episodes))
        mean_rewards = np.empty((n_actions + 1, episodes))
        shifts = np.zeros((n_actions, episodes))
        with torch_threads(1):
            for episode in range(episodes):
                reset_seed = replay.reset_seed(episode)
                eps = np.random.default_rng([seed, episode]).standard_normal(limit)
                # Row 0 is the unperturbed episode, row d + 1 the one with dimension d perturbed.
                for row, dimension in enumerate([None, *range(n_actions)]):
                    rewards, shift = _episode(
                        policy, task, reset_seed, limit, dimension, noise_scale, eps,
                        exploration_noise,
                    )  # fmt: skip
                    returns[row, episode] = rewards.sum()
                    mean_rewards[row, episode] = rewards.mean()
                    if dimension is not None:
                        shifts[dimension, episode] = shift
                    if progress is not None:
                        progress(episode * (n_actions + 1) + row + 1, episodes * (n_actions + 1))
        action_names = list(task.action_names)

    return_differences = returns[1:] - returns[0]
    reward_differences = mean_rewards[1:] - mean_rewards[0]

    def interval(differences: np.ndarray) -> np.ndarray:
        # Episodes resampled with replacement, the same draws for every row and quantity.
        rng = np.random.default_rng([seed, 2**31 - 1])
        _, low, high = bootstrap_band(differences.T, bootstrap_resamples, confidence, rng)
        return np.stack([low, high], axis=1)

    timeline_step, record = stage_record(run.records("timeline"), step)
    weights = coefficients = applied = None
    rho = p_value = None
    return_effects = return_differences.mean(axis=1)
    if record is not None:
        weights = np.asarray(record["weights"], dtype=np.float64)
        applied = bool(record.get("applied", True))
        if record.get("action_coefficients") is not None:
            coefficients = np.asarray(record["action_coefficients"], dtype=np.float64)
        rho, p_value = spearman(weights, np.abs(return_effects))
    return InterventionResult(
        task_id=run.task_id,
        step=step,
        action_names=action_names,
        timeline_step=timeline_step,
        weights=None if weights is None else weights.tolist(),
        action_coefficients=None if coefficients is None else coefficients.tolist(),
        weights_applied=applied,
        baseline_returns=returns[0].tolist(),
        perturbed_returns=returns[1:].tolist(),
        baseline_mean_rewards=mean_rewards[0].tolist(),
        perturbed_mean_rewards=mean_rewards[1:].tolist(),
        return_effects=return_effects.tolist(),
        return_ci=interval(return_differences).tolist(),
        reward_effects=reward_differences.mean(axis=1).tolist(),
        reward_ci=interval(reward_differences).tolist(),
        action_shift=shifts.mean(axis=1).tolist(),
        spearman_rho=rho,
        spearman_p=p_value,
        settings=InterventionSettings(
            episodes=episodes,
            noise_scale=noise_scale,
            seed=seed,
            max_episode_steps=limit,
            bootstrap_resamples=bootstrap_resamples,
            confidence=confidence,
            perturbation=(
                f"{policy.distribution}_std"
                if policy.distribution != "deterministic"
                else f"exploration_noise={exploration_noise}"
            ),
            reset_seeds="evaluation episodes 0..episodes-1",
        ),
        seconds=time.perf_counter() - started,
    )


def _episode(
    policy: Any,
    task: Any,
    reset_seed: int,
    limit: int,
    dimension: int | None,
    noise_scale: float,
    eps: np.ndarray,
    exploration_noise: float,
) -> tuple[np.ndarray, float]:
    """Rewards of one episode with `dimension` perturbed (None: none), and the mean |change| of
    that dimension's action."""
    import torch

    observation, _ = task.reset(seed=reset_seed)
    rewards: list[float] = []
    shift = 0.0
    terminated = truncated = False
    with torch.no_grad():
        while not (terminated or truncated) and len(rewards) < limit:
            mean, log_std = policy(torch.as_tensor(observation, dtype=torch.float32)[None])
            unperturbed = policy.squash(mean[0]) if log_std is not None else mean[0]
            action = unperturbed.clone()
            if dimension is not None:
                t = len(rewards)
                if log_std is not None:
                    delta = noise_scale * float(log_std[0, dimension].exp()) * float(eps[t])
                    action[dimension] = policy.squash(mean[0, dimension] + delta)
                else:
                    delta = noise_scale * exploration_noise * float(eps[t])
                    action[dimension] = torch.clamp(action[dimension] + delta, -1.0, 1.0)
                shift += abs(float(action[dimension] - unperturbed[dimension]))
            observation, reward, terminated, truncated, _ = task.step(action.numpy())
            rewards.append(float(reward))
    return np.asarray(rewards), shift / max(len(rewards), 1)


def stage_record(
    records: Sequence[Mapping[str, Any]], step: int
) -> tuple[int | None, Mapping[str, Any] | None]:
    """The timeline record nearest to and not after `step`: (its step, it), or (None, None)."""
    earlier = [r for r in records if int(r["step"]) <= step]
    if not earlier:
        return None, None
    record = max(earlier, key=lambda r: int(r["step"]))
    return int(record["step"]), record


def spearman(x: np.ndarray, y: np.ndarray) -> tuple[float | None, float | None]:
    """Spearman's rho (average ranks for ties) and its two-sided p-value: exact over all rank
    permutations up to 8 values, scipy's t approximation above. (None, None) if x or y is
    constant, where the rank correlation is undefined."""
    from scipy import stats

    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    if x.size < 2 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return None, None
    rank_x, rank_y = stats.rankdata(x), stats.rankdata(y)
    rho = float(np.corrcoef(rank_x, rank_y)[0, 1])
    if x.size > _EXACT_PERMUTATION_LIMIT:
        return rho, float(stats.spearmanr(x, y).pvalue)
    permuted = np.array(list(itertools.permutations(rank_y)))
    centred_x = rank_x - rank_x.mean()
    centred = permuted - rank_y.mean()
    rhos = centred @ centred_x / (np.linalg.norm(centred, axis=1) * np.linalg.norm(centred_x))
    return rho, float(np.mean(np.abs(rhos) >= abs(rho) - 1e-12))
