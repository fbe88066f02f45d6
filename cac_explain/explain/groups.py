"""Runs of one task and variant over seeds, explained as a group.

A researcher trusts a stage only if it shows across seeds. For a group (the runs of one task and
one variant, `cac_explain.compare.variant_labels`, one per seed) this module gives

* the group timeline: at the causal steps every seed has, the mean weight of each action
  dimension over seeds with a band of that mean (`compare.aggregates.seed_band`, as
  `cac-explain compare` draws learning curves: the seeds' range below MIN_SEEDS_FOR_CI seeds, a
  percentile bootstrap interval with seeds resampled from there on), and each seed's own weights;
* the group's stages: the stage detector (`stages.weight_change_points`, as `detect_stages` cuts) on
  the mean weights, and for each change between stages in how many seeds it appears: a seed
  shows a change if one of its own stage boundaries lies within `tolerance` env steps of the
  group's and the dimension that moved most there moved the same way, by at least
  `MIN_WEIGHT_CHANGE`, across that seed's boundary;
* the median seed by final success (then return), whose scene a dashboard shows by default.

The functions take `SeedSeries` (arrays), so a server can build them from its snapshots and a
script from `Run`s (`seed_series`).
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
from pydantic import Field

from cac_explain.explain.schema import ExplainResult
from cac_explain.explain.stages import (
    MIN_WEIGHT_CHANGE,
    detect_stages,
    format_step,
    significant_boundaries,
    weight_change_points,
    weight_matrix,
    weight_noise,
)
from cac_explain.runs.episodes import success_between

if TYPE_CHECKING:
    from cac_explain.runs import Run

PROGRESS_METRICS = ("success_rate", "mean_return")
# Beside the evaluations: the share of training episodes that succeeded between one evaluation
# and the one before (`runs.episodes.success_between`). Under a fixed task configuration an
# evaluation is one episode repeated (docs/study.md), so its success rate is 0 or 1, while some
# fifty training episodes end between two evaluations of the hammer study.
TRAINING_SUCCESS = "training_success"
BAND_LEVEL = 0.9
BAND_RESAMPLES = 2000
BAND_SEED = 0  # the bootstrap's own seed: the same group gives the same band
# A group shown or exported has two seeds or more: one seed's mean is that seed, its band nothing.
MIN_GROUP_RUNS = 2


@dataclass(frozen=True)
class GroupMembers:
    """Which runs form a group: one task, one variant (`compare.variant_labels`), over seeds."""

    id: str  # stable across servers and restarts: a hash of the task and the variant
    task_id: str
    variant: str
    members: tuple[int, ...]  # indices into the runs given, ordered by seed (then run id)


def group_members(
    runs: Sequence[Run], run_ids: Sequence[str], *, min_runs: int = 1
) -> list[GroupMembers]:
    """The groups of `runs` (named by `run_ids`) with at least `min_runs` runs each, in the order
    their first run appears."""
    import hashlib

    from cac_explain.compare.comparison import variant_labels

    found: dict[tuple[str, str], list[int]] = {}
    for index, (run, label) in enumerate(zip(runs, variant_labels(list(runs)), strict=True)):
        found.setdefault((run.task_id, label), []).append(index)
    groups = []
    for (task_id, variant), indices in found.items():
        if len(indices) < min_runs:
            continue
        indices.sort(key=lambda i: (runs[i].seed is None, runs[i].seed or 0, run_ids[i]))
        digest = hashlib.sha1(f"{task_id}\0{variant}".encode()).hexdigest()[:12]
        groups.append(GroupMembers(digest, task_id, variant, tuple(indices)))
    return groups


@dataclass(frozen=True)
class SeedSeries:
    """What the group needs of one seed's run."""

    run_id: str
    seed: int | None
    steps: np.ndarray  # causal steps, ascending
    weights: np.ndarray  # (len(steps), n_actions)
    stage_starts: tuple[int, ...]  # start step of each of its stages after the first
    # Each weight's sampling sd at each causal step (`stages.weight_noise`; NaN where a step has
    # no bootstrap interval), None when the run recorded none.
    weight_sd: np.ndarray | None = None
    causal_interval: int | None = None  # the run's I (None: unknown, read from the steps)
    # Evaluations: steps and, per progress metric (PROGRESS_METRICS and TRAINING_SUCCESS),
    # values (NaN where an evaluation lacks it).
    eval_steps: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0, np.int64))
    eval_values: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)
    # Post hoc evaluations (`cac-explain evaluate`): per protocol, (checkpoint steps, the share of
    # their episodes that succeeded).
    posthoc: dict[str, tuple[np.ndarray, np.ndarray]] = dataclasses.field(default_factory=dict)

    def final(self, metric: str, budget_step: int | None = None) -> float | None:
        """The metric's final value as `compare` scores it (`compare.comparison.final_score`):
        the mean over the evaluations in the last 10 % of `budget_step` (default: this seed's
        last evaluation), or the last one at or before it where none falls there; None if it was
        never evaluated."""
        from cac_explain.compare.comparison import final_window_mean

        values = self.eval_values.get(metric, np.zeros(0))
        keep = np.isfinite(values)
        steps, values = self.eval_steps[keep], values[keep]
        if budget_step is None:
            budget_step = int(steps[-1]) if len(steps) else 0
        score = final_window_mean(steps, values, budget_step)
        return None if np.isnan(score) else score


@dataclass(frozen=True)
class GroupTimeline:
    steps: np.ndarray  # the causal steps every seed has
    mean: np.ndarray  # (n_steps, n_actions)
    low: np.ndarray
    high: np.ndarray
    per_seed: np.ndarray  # (n_seeds, n_steps, n_actions)
    level: float
    interval: str  # what the band is: the seeds' range below MIN_SEEDS_FOR_CI seeds, else a CI


class GroupStage(ExplainResult):
    """A stage of the group's mean timeline."""

    index: int = Field(description="the stage's position in the group's stages, from 0")
    start_step: int
    end_step: int
    mean_weights: dict[str, float] = Field(description="action name -> mean over seeds and steps")
    leading: str | None = Field(
        description="the dimension whose mean weight moved most from the stage before (null: "
        "the first stage)"
    )
    change: tuple[float, float] | None = Field(description="its mean weight before and after")
    seeds_showing: int | None = Field(
        description="seeds whose own stages change that dimension the same way near this step"
    )
    n_seeds: int
    sentence: str = Field(description="e.g. '... rises from 0.95 to 1.40 ..., in 3 of 3 seeds'")


def seed_series(run: Run, run_id: str | None = None) -> SeedSeries:
    """A run's `SeedSeries` (its stages detected here)."""
    if len(run.timeline):
        steps, weights = weight_matrix(run)
    else:
        steps, weights = np.zeros(0, np.int64), np.zeros((0, len(run.action_names)))
    stages = detect_stages(run)
    noise = weight_noise(run) if len(run.timeline) else None
    metrics = run.metrics
    has_evals = len(metrics) > 0 and "step" in metrics
    eval_steps = metrics["step"].to_numpy(dtype=np.int64) if has_evals else np.zeros(0, np.int64)
    eval_values = {
        metric: pd.to_numeric(metrics[metric], errors="coerce").to_numpy(dtype=float)
        for metric in PROGRESS_METRICS
        if has_evals and metric in metrics
    }
    eval_values[TRAINING_SUCCESS] = success_between(run.training_episodes(), eval_steps)
    return SeedSeries(
        run_id=run_id or run.path.name,
        seed=run.seed,
        steps=steps,
        weights=weights,
        stage_starts=tuple(stage.start_step for stage in stages[1:]),
        weight_sd=None if noise is None else noise[0],
        causal_interval=run.causal_interval,
        eval_steps=eval_steps,
        eval_values=eval_values,
        posthoc=posthoc_rates(run),
    )


def posthoc_rates(run: Run) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per post hoc protocol of the run (`cac-explain evaluate`): its checkpoint steps and the
    share of each one's episodes that succeeded (protocols without a success signal left out)."""
    rates = {}
    counts = run.posthoc_checkpoints.dropna(subset=["successes"])
    for protocol, rows in counts.groupby("protocol"):
        rate = rows["successes"] / rows["episodes"]
        rates[str(protocol)] = (rows["step"].to_numpy(dtype=np.int64), rate.to_numpy(dtype=float))
    return rates


def group_timeline(series: Sequence[SeedSeries], level: float = BAND_LEVEL) -> GroupTimeline:
    """Mean weights over seeds with their band (`compare.aggregates.seed_band`: the seeds'
    range below MIN_SEEDS_FOR_CI seeds, else a bootstrap interval), at the steps all seeds
    share."""
    if not series:
        raise ValueError("a group needs at least one run")
    from cac_explain.compare.aggregates import seed_band

    shared = series[0].steps
    for one in series[1:]:
        shared = np.intersect1d(shared, one.steps)
    per_seed = np.stack([one.weights[np.searchsorted(one.steps, shared)] for one in series])
    n_steps, n_actions = per_seed.shape[1:]
    flat = per_seed.reshape(len(series), n_steps * n_actions)
    mean, low, high, interval = seed_band(
        flat, BAND_RESAMPLES, level, np.random.default_rng(BAND_SEED)
    )
    shape = (n_steps, n_actions)
    return GroupTimeline(
        steps=shared,
        mean=mean.reshape(shape),
        low=low.reshape(shape),
        high=high.reshape(shape),
        per_seed=per_seed,
        level=level,
        interval=interval,
    )


def group_progress(
    series: Sequence[SeedSeries], metric: str, level: float = BAND_LEVEL
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(steps, mean, low, high) of an evaluation metric over seeds, at the evaluation steps
    where every seed has a value; empty arrays when none has. The band is `group_timeline`'s
    kind (the seeds' range below MIN_SEEDS_FOR_CI seeds)."""
    from cac_explain.compare.aggregates import seed_band

    shared: np.ndarray | None = None
    for one in series:
        values = one.eval_values.get(metric)
        steps = np.zeros(0, np.int64) if values is None else one.eval_steps[np.isfinite(values)]
        shared = steps if shared is None else np.intersect1d(shared, steps)
    if shared is None or not len(shared):
        empty = np.zeros(0)
        return np.zeros(0, np.int64), empty, empty, empty
    matrix = np.stack(
        [
            one.eval_values[metric][
                [int(np.flatnonzero(one.eval_steps == step)[-1]) for step in shared]
            ]
            for one in series
        ]
    )
    mean, low, high, _ = seed_band(matrix, BAND_RESAMPLES, level, np.random.default_rng(BAND_SEED))
    return shared, mean, low, high


def group_posthoc(
    series: Sequence[SeedSeries], protocol: str, level: float = BAND_LEVEL
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(steps, mean, low, high) over seeds of the post hoc success under ``protocol``, at the
    checkpoints every seed has it for (the band: `group_timeline`'s kind); empty arrays when a
    seed has none."""
    from cac_explain.compare.aggregates import seed_band

    empty = np.zeros(0)
    if not series or any(protocol not in one.posthoc for one in series):
        return np.zeros(0, np.int64), empty, empty, empty
    shared = series[0].posthoc[protocol][0]
    for one in series[1:]:
        shared = np.intersect1d(shared, one.posthoc[protocol][0])
    if not len(shared):
        return np.zeros(0, np.int64), empty, empty, empty
    rows = []
    for one in series:
        steps, rates = one.posthoc[protocol]
        rows.append(rates[np.searchsorted(steps, shared)])
    matrix = np.stack(rows)
    mean, low, high, _ = seed_band(matrix, BAND_RESAMPLES, level, np.random.default_rng(BAND_SEED))
    return shared, mean, low, high


def group_stages(
    series: Sequence[SeedSeries],
    action_names: Sequence[str],
    *,
    timeline: GroupTimeline | None = None,
    tolerance: int | None = None,
    max_stages: int = 6,
) -> list[GroupStage]:
    """Stages of the group's mean timeline (`timeline`, computed here if not given) and, for
    each change, how many seeds show it. `tolerance` (env steps; default: two causal intervals,
    or a twentieth of the span if more) is how far a seed's own boundary may lie from the
    group's.

    The boundaries are cut as `detect_stages` cuts a run's (`weight_change_points`, then
    `significant_boundaries` against the sampling noise of the mean, the seeds' own bootstrap
    noise combined), so a group of one seed has exactly that seed's stages."""
    timeline = timeline or group_timeline(series)
    steps, mean = timeline.steps, timeline.mean
    if len(steps) == 0:
        return []
    change_points = weight_change_points(mean, max_stages=max_stages)
    noise = mean_noise(series, steps)
    if noise is not None:
        change_points = significant_boundaries(mean, noise, change_points)
    bounds = [0, *change_points, len(steps)]
    names = list(action_names)
    # A stage starts where the data of its first interval begins, as `detect_stages` says it:
    # the previous stage's last causal step; the first, one interval before its first.
    intervals = {one.causal_interval for one in series}
    interval = intervals.pop() if len(intervals) == 1 and None not in intervals else None
    if interval is None:
        interval = int(np.median(np.diff(steps))) if len(steps) > 1 else int(steps[0])
    if tolerance is None:
        tolerance = max(2 * interval, int(steps[-1] - steps[0]) // 20)
    stages: list[GroupStage] = []
    previous: np.ndarray | None = None
    for first, stop in itertools.pairwise(bounds):
        means = mean[first:stop].mean(axis=0)
        start_step = int(steps[first - 1]) if first else max(0, int(steps[0]) - interval)
        end_step = int(steps[stop - 1])
        leading = change = showing = None
        if previous is not None:
            moved = means - previous
            lead = int(np.argmax(np.abs(moved)))
            leading, change = names[lead], (float(previous[lead]), float(means[lead]))
            showing = sum(
                _seed_shows(one, start_step, lead, np.sign(moved[lead]), tolerance)
                for one in series
            )
        stages.append(
            GroupStage(
                index=len(stages),
                start_step=start_step,
                end_step=end_step,
                mean_weights={n: float(v) for n, v in zip(names, means, strict=True)},
                leading=leading,
                change=change,
                seeds_showing=showing,
                n_seeds=len(series),
                sentence=_sentence(start_step, end_step, leading, change, showing, len(series)),
            )
        )
        previous = means
    return stages


def mean_noise(series: Sequence[SeedSeries], steps: np.ndarray) -> np.ndarray | None:
    """The sampling sd of the mean weight over seeds at `steps` (seeds independent:
    sqrt(sum of their variances) / n); NaN where a seed has no interval there, None when no seed
    recorded intervals."""
    if all(one.weight_sd is None for one in series):
        return None
    variances = []
    for one in series:
        rows = np.searchsorted(one.steps, steps)
        sd = one.weight_sd
        variances.append(
            np.full((len(steps), one.weights.shape[1]), np.nan) if sd is None else sd[rows] ** 2
        )
    return np.sqrt(np.sum(variances, axis=0)) / len(series)


def _seed_shows(
    one: SeedSeries, group_start: int, dimension: int, direction: float, tolerance: int
) -> bool:
    """Whether the seed has a boundary near `group_start` across which `dimension` moved in
    `direction` by at least MIN_WEIGHT_CHANGE (its own stages' means on either side)."""
    starts = [s for s in one.stage_starts if abs(s - group_start) <= tolerance]
    # Its stages as `detect_stages` bounds them: a stage holds the causal steps after its start.
    bounds = [-np.inf, *one.stage_starts, np.inf]
    for start in starts:
        index = bounds.index(start)
        before = (one.steps > bounds[index - 1]) & (one.steps <= start)
        after = (one.steps > start) & (one.steps <= bounds[index + 1])
        if before.any() and after.any():
            moved = one.weights[after, dimension].mean() - one.weights[before, dimension].mean()
            if np.sign(moved) == direction and abs(moved) >= MIN_WEIGHT_CHANGE:
                return True
    return False


def _sentence(
    start: int,
    end: int,
    leading: str | None,
    change: tuple[float, float] | None,
    showing: int | None,
    n_seeds: int,
) -> str:
    span = f"{format_step(start)}-{format_step(end)}"
    if leading is None or change is None:
        return f"{span}: the first stage, over {n_seeds} seed{'s' if n_seeds != 1 else ''}"
    verb = "rises" if change[1] > change[0] else "falls"
    return (
        f"{span}: {leading} {verb} from {change[0]:.2f} to {change[1]:.2f} (mean over seeds), "
        f"in {showing} of {n_seeds} seeds"
    )


def median_seed(series: Sequence[SeedSeries]) -> SeedSeries:
    """The seed in the middle by final success, then final return (the lower middle of an even
    count), each scored as `compare` scores a run: over the last 10 % of the step budget, the
    last evaluation step every evaluated seed reached; runs without evaluations sort first."""
    if not series:
        raise ValueError("a group needs at least one run")
    lasts = [int(one.eval_steps[-1]) for one in series if len(one.eval_steps)]
    budget = min(lasts) if lasts else None

    def key(one: SeedSeries) -> tuple[float, float]:
        success, final_return = (one.final(m, budget) for m in ("success_rate", "mean_return"))
        return (
            -np.inf if success is None else success,
            -np.inf if final_return is None else final_return,
        )

    ordered = sorted(series, key=key)
    return ordered[(len(ordered) - 1) // 2]
