"""What a handful of seeds can say: the name an interval over seeds deserves, the probability of
improvement with its interval, and how many seeds a difference needs.

- **Intervals over few seeds.** A percentile bootstrap of the mean over n seeds covers the true
  mean far less often than its nominal level when n is small: at n = 3 it is the seeds' range
  [min, max] (each replicate's lowest mean is the lowest seed with probability 1/27 > 2.5 %), whose
  coverage of a symmetric distribution's centre is 1 - 2 (1/2)^3 = 75 %, not 95 %.
  ``bootstrap_coverage`` simulates the coverage; ``aggregates.MIN_SEEDS_FOR_CI`` is the smallest
  seed count at which it reaches 90 % for every distribution in ``COVERAGE_DISTRIBUTIONS`` (a
  normal, and success rates that are mostly 0 as on a hard task), as ``scripts/seed_coverage.py``
  prints.
  Below it, an interval over seeds is reported as what it is, the seeds' range
  (``aggregates.seed_band``, ``aggregates.interval_estimates``), never as a confidence interval.
- **Probability of improvement** P(X > Y) (rliable's, `aggregates.probability_of_improvement`)
  with a percentile interval from resampling each algorithm's seeds within each task.
- **Seeds needed**, as in Colas, Sigaud and Oudeyer (2018), "How many random seeds? Statistical
  power analysis in deep reinforcement learning experiments": a two-sided two-sample t-test
  (Student's, pooled standard deviation) at level ``alpha``; its power is that of the noncentral t
  distribution. For a pair of algorithms: the smallest difference of mean scores the present
  seeds detect with 80 % power, and the seeds per algorithm that differences of 0.1, 0.2, 0.3
  would need at the spread observed.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.optimize
import scipy.stats

from cac_explain.compare.aggregates import (
    MIN_SEEDS_FOR_CI,
    as_task_scores,
    probability_of_improvement,
)

POWER = 0.8
ALPHA = 0.05
# The differences of mean score (success rate) whose seed counts `seeds_needed_table` reports.
DIFFERENCES = (0.1, 0.2, 0.3)
MAX_SEEDS = 100_000


# ------------------------------------------------------------------------------ coverage
# Each: (a sampler of (trials, n) scores, the true mean). Success rates on a hard task are mostly
# 0 with a few learnt seeds: a point mass at 0 with probability 0.6, else uniform on [0, 1].
COVERAGE_DISTRIBUTIONS: dict[str, tuple[Callable[[np.random.Generator, tuple], np.ndarray], float]]
COVERAGE_DISTRIBUTIONS = {
    "normal": (lambda rng, shape: rng.normal(0.0, 1.0, size=shape), 0.0),
    "mostly zero": (
        lambda rng, shape: np.where(rng.random(shape) < 0.6, 0.0, rng.random(shape)),
        0.4 * 0.5,
    ),
}


def bootstrap_coverage(
    n_seeds: int,
    distribution: str = "normal",
    *,
    trials: int = 2000,
    reps: int = 1000,
    confidence: float = 0.95,
    seed: int = 0,
) -> float:
    """The share of ``trials`` simulated studies of ``n_seeds`` seeds whose percentile bootstrap
    interval of the mean (``reps`` replicates, level ``confidence``) holds the true mean."""
    if n_seeds < 1:
        raise ValueError(f"a study has at least one seed, got {n_seeds}")
    if distribution not in COVERAGE_DISTRIBUTIONS:
        raise ValueError(f"distribution is one of {list(COVERAGE_DISTRIBUTIONS)}")
    sample, true_mean = COVERAGE_DISTRIBUTIONS[distribution]
    rng = np.random.default_rng(seed)
    studies = sample(rng, (trials, n_seeds))
    draws = rng.integers(0, n_seeds, size=(trials, reps, n_seeds))
    means = np.take_along_axis(studies[:, None, :], draws, axis=2).mean(axis=2)
    tail = (1 - confidence) / 2
    low, high = np.quantile(means, [tail, 1 - tail], axis=1)
    return float(np.mean((low <= true_mean) & (true_mean <= high)))


# ------------------------------------------------------------------------------ improvement
@dataclass(frozen=True)
class Improvement:
    probability: float
    low: float
    high: float
    interval: str  # what the interval is (see `improvement_interval`)
    n_x: int  # the fewest seeds of X on a task
    n_y: int


def improvement_interval(
    x: Sequence[np.ndarray],
    y: Sequence[np.ndarray],
    *,
    reps: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
) -> Improvement:
    """P(X > Y) and its percentile interval, each algorithm's seeds resampled within each task
    (rliable's stratified bootstrap of the probability of improvement). Below
    ``MIN_SEEDS_FOR_CI`` seeds of either algorithm the interval under-covers and is named so."""
    tasks_x, tasks_y = as_task_scores(x), as_task_scores(y)
    if len(tasks_x) != len(tasks_y):
        raise ValueError("both algorithms need scores on the same tasks")
    rng = np.random.default_rng(seed)
    per_task = []
    for task_x, task_y in zip(tasks_x, tasks_y, strict=True):
        draws_x = task_x[rng.integers(0, task_x.size, size=(reps, task_x.size))]
        draws_y = task_y[rng.integers(0, task_y.size, size=(reps, task_y.size))]
        greater = (draws_x[:, :, None] > draws_y[:, None, :]).mean(axis=(1, 2))
        ties = (draws_x[:, :, None] == draws_y[:, None, :]).mean(axis=(1, 2))
        per_task.append(greater + 0.5 * ties)
    replicates = np.mean(per_task, axis=0)
    tail = (1 - confidence) / 2
    low, high = np.quantile(replicates, [tail, 1 - tail])
    n_x, n_y = min(t.size for t in tasks_x), min(t.size for t in tasks_y)
    level = f"{round(100 * confidence)}%"
    if min(n_x, n_y) >= MIN_SEEDS_FOR_CI:
        interval = f"{level} CI"
    else:
        interval = f"{level} bootstrap interval, under-covers below {MIN_SEEDS_FOR_CI} seeds"
    return Improvement(
        probability=probability_of_improvement(tasks_x, tasks_y),
        low=float(low),
        high=float(high),
        interval=interval,
        n_x=n_x,
        n_y=n_y,
    )


# ------------------------------------------------------------------------------ power
def t_test_power(n_x: int, n_y: int, effect_size: float, alpha: float = ALPHA) -> float:
    """Power of a two-sided two-sample Student t-test at level ``alpha`` with ``n_x`` and ``n_y``
    seeds when the means differ by ``effect_size`` pooled standard deviations."""
    if min(n_x, n_y) < 2:
        raise ValueError("a t-test needs at least two seeds per algorithm")
    df = n_x + n_y - 2
    noncentrality = abs(effect_size) / math.sqrt(1 / n_x + 1 / n_y)
    critical = scipy.stats.t.ppf(1 - alpha / 2, df)
    return float(
        scipy.stats.nct.sf(critical, df, noncentrality)
        + scipy.stats.nct.cdf(-critical, df, noncentrality)
    )


def seeds_needed(
    difference: float, sd: float, *, alpha: float = ALPHA, power: float = POWER
) -> int | None:
    """The fewest seeds per algorithm (equal numbers) at which the t-test detects a difference
    of mean scores ``difference`` with ``power``, given the scores' standard deviation ``sd``;
    None when more than ``MAX_SEEDS`` would be needed or the spread is unknown."""
    if not (math.isfinite(sd) and sd > 0) or difference <= 0:
        return None
    effect = difference / sd

    def enough(n: int) -> bool:
        return t_test_power(n, n, effect, alpha) >= power

    if not enough(MAX_SEEDS):
        return None
    low, high = 2, 2
    while not enough(high):
        low, high = high, high * 2
    while low < high:  # power grows with n: bisect for the first n that is enough
        middle = (low + high) // 2
        if enough(middle):
            high = middle
        else:
            low = middle + 1
    return high


def detectable_difference(
    n_x: int, n_y: int, sd: float, *, alpha: float = ALPHA, power: float = POWER
) -> float | None:
    """The smallest difference of mean scores that ``n_x`` and ``n_y`` seeds detect with
    ``power`` at the standard deviation ``sd``; None with fewer than two seeds a side or no
    spread."""
    if min(n_x, n_y) < 2 or not (math.isfinite(sd) and sd > 0):
        return None
    effect = scipy.optimize.brentq(
        lambda d: t_test_power(n_x, n_y, d, alpha) - power, 1e-9, 1e3, xtol=1e-10
    )
    return float(effect * sd)


def pooled_sd(x: np.ndarray, y: np.ndarray) -> float:
    """The pooled standard deviation of two samples (NaN with fewer than three values)."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    df = x.size + y.size - 2
    if df < 1:
        return math.nan
    squares = ((x - x.mean()) ** 2).sum() + ((y - y.mean()) ** 2).sum()
    return float(math.sqrt(squares / df))


@dataclass(frozen=True)
class SeedsNeeded:
    task_id: str
    variant_x: str
    variant_y: str
    n_x: int
    n_y: int
    pooled_sd: float
    detectable_difference: float | None  # at POWER with the present seeds
    seeds_needed: dict[float, int | None]  # per difference in DIFFERENCES, seeds per algorithm


def seeds_needed_for(
    task_id: str, variant_x: str, x: np.ndarray, variant_y: str, y: np.ndarray
) -> SeedsNeeded:
    """The power analysis of one pair of variants on one task, from their per-seed scores."""
    sd = pooled_sd(x, y)
    return SeedsNeeded(
        task_id=task_id,
        variant_x=variant_x,
        variant_y=variant_y,
        n_x=len(x),
        n_y=len(y),
        pooled_sd=sd,
        detectable_difference=detectable_difference(len(x), len(y), sd),
        seeds_needed={d: seeds_needed(d, sd) for d in DIFFERENCES},
    )
