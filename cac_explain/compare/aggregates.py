"""Aggregate metrics over tasks with stratified bootstrap confidence intervals (rliable).

The definitions are those of Agarwal et al. (2021), "Deep RL at the Edge of the Statistical
Precipice", as the ``rliable`` package implements them (``rliable.metrics``), for scores in
``[0, 1]`` per run and task:

- median: the median over tasks of each task's mean score;
- IQM: the interquartile mean, the 25%-trimmed mean of all run scores pooled over tasks;
- mean: the mean over tasks of each task's mean score;
- optimality gap: ``gamma`` minus the mean of all scores clipped at ``gamma`` (lower is better).

Interval estimates follow ``rliable.library.get_interval_estimates``: a stratified bootstrap
that resamples runs with replacement within each task (tasks are kept, so every replicate
covers every task) and percentile intervals of the replicates. rliable's bootstrap itself is
not used because it needs ``arch`` 7, which no longer imports under pandas 3; this one is
vectorised over replicates and also accepts a different number of runs per task, where it
reduces to rliable's on a rectangular score matrix.

Below ``MIN_SEEDS_FOR_CI`` runs in all a percentile bootstrap under-covers badly (at three seeds
it is the seeds' range, which holds a symmetric distribution's centre 75 % of the time; see
``seed_statistics``), so there the interval reported is the range the statistic takes over every
resample, from each task's lowest run to its highest, and it is named the seeds' range. Runs are
counted over tasks: the stratified bootstrap's interval of a mean over tasks rests on all of them
(8 runs on each of 4 tasks cover about 95 %, `tests/compare/test_compare_aggregates.py`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.stats

# Per task: the scores of that task's runs. A rectangular (runs x tasks) matrix is one case.
TaskScores = Sequence[np.ndarray]
# A statistic of replicated scores: per task an array (replicates, runs) -> (replicates,).
Statistic = Callable[[Sequence[np.ndarray]], np.ndarray]

DEFAULT_REPS = 2000
DEFAULT_CONFIDENCE = 0.95
# The smallest seed count at which a 95 % percentile bootstrap of the mean covered at least 90 %
# for every distribution of `seed_statistics.COVERAGE_DISTRIBUTIONS` (scripts/seed_coverage.py
# prints the table it was chosen from).
MIN_SEEDS_FOR_CI = 15
RANGE_NAME = "seeds' range"


def interval_name(n_seeds: int, confidence: float = DEFAULT_CONFIDENCE) -> str:
    """What an interval over ``n_seeds`` seeds is: a confidence interval only from
    ``MIN_SEEDS_FOR_CI`` seeds on; below, the seeds' range."""
    if n_seeds >= MIN_SEEDS_FOR_CI:
        return f"{round(100 * confidence)}% CI"
    return RANGE_NAME


def bootstrap_band(
    values: np.ndarray, reps: int, confidence: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean over the rows at every column and the percentile bootstrap interval of that mean,
    rows resampled with replacement. One row gives a band of zero width."""
    n_rows = values.shape[0]
    draws = rng.integers(0, n_rows, size=(reps, n_rows))
    means = values[draws].mean(axis=1)
    tail = (1 - confidence) / 2
    low, high = np.quantile(means, [tail, 1 - tail], axis=0)
    return values.mean(axis=0), low, high


def seed_band(
    values: np.ndarray, reps: int, confidence: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray, str]:
    """Mean over seeds (rows) at every column, an interval of that mean, and the interval's
    name: from ``MIN_SEEDS_FOR_CI`` seeds on the percentile bootstrap interval (seeds resampled),
    below it the seeds' range (their minimum and maximum)."""
    values = np.asarray(values, dtype=float)
    name = interval_name(values.shape[0], confidence)
    if name == RANGE_NAME:
        return values.mean(axis=0), values.min(axis=0), values.max(axis=0), name
    return (*bootstrap_band(values, reps, confidence, rng), name)


def _task_means(scores: Sequence[np.ndarray]) -> np.ndarray:
    return np.stack([task.mean(axis=-1) for task in scores], axis=-1)


def _pooled(scores: Sequence[np.ndarray]) -> np.ndarray:
    return np.concatenate(scores, axis=-1)


def median(scores: Sequence[np.ndarray]) -> np.ndarray:
    return np.median(_task_means(scores), axis=-1)


def mean(scores: Sequence[np.ndarray]) -> np.ndarray:
    return np.mean(_task_means(scores), axis=-1)


def iqm(scores: Sequence[np.ndarray]) -> np.ndarray:
    return scipy.stats.trim_mean(_pooled(scores), proportiontocut=0.25, axis=-1)


def optimality_gap(scores: Sequence[np.ndarray], gamma: float = 1.0) -> np.ndarray:
    return gamma - np.mean(np.minimum(_pooled(scores), gamma), axis=-1)


# In the order and with the names of the paper's Fig. 4; `higher_is_better` orders a legend.
AGGREGATES: dict[str, Statistic] = {
    "Median": median,
    "IQM": iqm,
    "Mean": mean,
    "Optimality Gap": optimality_gap,
}
HIGHER_IS_BETTER = {"Median": True, "IQM": True, "Mean": True, "Optimality Gap": False}


@dataclass(frozen=True)
class IntervalEstimate:
    metric: str
    estimate: float
    low: float
    high: float
    n_tasks: int
    n_runs: int
    interval: str  # "95% CI", or below MIN_SEEDS_FOR_CI runs in all the seeds' range


def as_task_scores(scores: np.ndarray | TaskScores) -> list[np.ndarray]:
    """Scores per task as 1-D float arrays: a (runs x tasks) matrix is split into its columns."""
    if isinstance(scores, np.ndarray):
        if scores.ndim != 2:
            raise ValueError(f"a score matrix is (runs x tasks); got shape {scores.shape}")
        tasks = [scores[:, m] for m in range(scores.shape[1])]
    else:
        tasks = [np.asarray(task, dtype=float).reshape(-1) for task in scores]
    tasks = [np.asarray(task, dtype=float) for task in tasks]
    if not tasks or any(task.size == 0 for task in tasks):
        raise ValueError("every task needs at least one run score")
    if any(not np.isfinite(task).all() for task in tasks):
        raise ValueError("scores must be finite (a run without evaluations has no score)")
    return tasks


def stratified_bootstrap(
    scores: np.ndarray | TaskScores, reps: int, rng: np.random.Generator
) -> list[np.ndarray]:
    """``reps`` replicates of the scores: per task an array (reps, runs of that task), each row
    that task's runs drawn with replacement."""
    tasks = as_task_scores(scores)
    return [task[rng.integers(0, task.size, size=(reps, task.size))] for task in tasks]


def interval_estimates(
    scores: np.ndarray | TaskScores,
    *,
    metrics: Sequence[str] = tuple(AGGREGATES),
    reps: int = DEFAULT_REPS,
    confidence: float = DEFAULT_CONFIDENCE,
    seed: int = 0,
) -> dict[str, IntervalEstimate]:
    """Point estimate and interval of each aggregate metric: the percentile interval of the
    stratified bootstrap (all metrics share the same replicates, as rliable's do), or, with
    fewer than ``MIN_SEEDS_FOR_CI`` runs over all tasks, the range of the metric over resamples
    (every metric is monotone in each score, so its ends are the metric of each task's lowest
    and of each task's highest runs)."""
    if reps < 1:
        raise ValueError(f"reps must be positive, got {reps}")
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must lie in (0, 1), got {confidence}")
    unknown = [name for name in metrics if name not in AGGREGATES]
    if unknown:
        raise ValueError(f"unknown aggregate metrics {unknown}; choose from {list(AGGREGATES)}")
    tasks = as_task_scores(scores)
    replicates = stratified_bootstrap(tasks, reps, np.random.default_rng(seed))
    tail = (1 - confidence) / 2
    interval = interval_name(sum(task.size for task in tasks), confidence)
    lowest = [np.full((1, task.size), task.min()) for task in tasks]
    highest = [np.full((1, task.size), task.max()) for task in tasks]
    results = {}
    for name in metrics:
        statistic = AGGREGATES[name]
        if interval == RANGE_NAME:
            ends = float(statistic(lowest)[0]), float(statistic(highest)[0])
            low, high = min(ends), max(ends)
        else:
            low, high = np.quantile(statistic(replicates), [tail, 1 - tail])
        results[name] = IntervalEstimate(
            metric=name,
            estimate=float(statistic([task[None, :] for task in tasks])[0]),
            low=float(low),
            high=float(high),
            n_tasks=len(tasks),
            n_runs=sum(task.size for task in tasks),
            interval=interval,
        )
    return results


def probability_of_improvement(x: TaskScores, y: TaskScores) -> float:
    """P(X > Y): per task the Mann-Whitney U statistic over run pairs (ties count one half),
    averaged over tasks (rliable.metrics.probability_of_improvement)."""
    tasks_x, tasks_y = as_task_scores(x), as_task_scores(y)
    if len(tasks_x) != len(tasks_y):
        raise ValueError("both algorithms need scores on the same tasks")
    per_task = []
    for task_x, task_y in zip(tasks_x, tasks_y, strict=True):
        greater = (task_x[:, None] > task_y[None, :]).mean()
        ties = (task_x[:, None] == task_y[None, :]).mean()
        per_task.append(greater + 0.5 * ties)
    return float(np.mean(per_task))
