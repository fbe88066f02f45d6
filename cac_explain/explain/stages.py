"""Training stages: spans of the causal-weight timeline where the weight vector holds steady.

``detect_stages(run)`` splits the timeline at change points of the weight vector (see
``changepoints``) and describes each stage by its mean weights, what changed against the stage
before, the dimensions it favours, and what the task's progress signals (success rate, reward
components, return) did meanwhile, read from the evaluation records, and how many of the stage's
training episodes succeeded, read from the train records.
"""

from __future__ import annotations

import itertools
import os
from statistics import NormalDist
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd
from pydantic import Field

from cac_explain.explain.changepoints import find_change_points
from cac_explain.explain.schema import ExplainResult

if TYPE_CHECKING:
    from cac_explain.runs import Run

# A weight moving by less than this (weights average 1) is no change: not in a sentence, and no
# stage boundary unless some dimension moves at least this much there.
MIN_WEIGHT_CHANGE = 0.05
# A progress signal is mentioned when it moved by at least this share of its range over the run.
MIN_PROGRESS_SHARE = 0.05
# A rate (a reward term that lives in [0, 1]) moves only by at least this much: with 10
# evaluation episodes, 0.0 -> 0.02 is no event, whatever share of a flat range it is.
MIN_RATE_CHANGE = 0.05
MAX_DIMENSIONS_IN_SENTENCE = 2
# "Above average" means by more than this: weights of 1.0004 against 0.9996 favour nothing.
DOMINANCE_MARGIN = 0.01
# The family-wise error rate of the boundary test: a boundary is kept only where some weight
# moves by more than sampling noise of the causal steps (their bootstrap intervals) allows at
# this level, Bonferroni-corrected over dimensions and boundaries (docs/export.md).
BOUNDARY_ALPHA = 0.05
SUCCESS_SIGNAL = "success_rate"
RETURN_SIGNAL = "mean_return"
REWARD_COMPONENT_PREFIX = "reward_components["


class Stage(ExplainResult):
    """One training stage.

    ``start_step`` is where the data of its first causal interval begins (the previous stage's
    ``end_step``; for the first stage, one interval before its first record), ``end_step`` the step
    of its last record, so the stages tile the timeline without gaps. ``changes`` maps each action
    dimension to (mean weight of the previous stage, mean weight of this one); the first stage
    compares against uniform weights, the agent's weights before its first causal step.
    ``progress`` maps each progress signal to (its value at the last evaluation at or before
    ``start_step``, or the stage's first evaluation, -> its last evaluation in the stage).
    Success is also counted over the whole stage, because one evaluation at a stage's end is a
    poor witness of it (under a fixed task configuration a deterministic policy repeats one
    episode, so each evaluation's rate is 0 or 1): ``evaluation_success`` is the mean success
    rate of the stage's evaluations and their number, ``training_success`` the training episodes
    that succeeded and the training episodes that ended in the stage. The sentence reads the
    other signals the same way: the stage's mean against the stage before's (the first stage:
    against the run's first evaluation), not ``progress``'s two ends.
    """

    index: int = Field(description="the stage's position in the run's stages, from 0")
    start_step: int
    end_step: int
    mean_weights: dict[str, float] = Field(description="action name -> mean weight in the stage")
    changes: dict[str, tuple[float, float]] = Field(
        description="action name -> (mean weight of the stage before, of this one)"
    )
    dominant: list[str] = Field(description="the action dimensions that lead this stage")
    progress: dict[str, tuple[float, float]] = Field(
        description="progress signal -> (value at the stage's start, at its last evaluation)"
    )
    sentence: str = Field(description="what happens in this stage, in words")
    change_uncertainty: dict[str, float] = Field(
        default_factory=dict,
        description="half-width of each change's interval at the run's bootstrap level (empty: "
        "the run recorded no bootstrap intervals)",
    )
    evaluation_success: tuple[float, int] | None = Field(
        default=None,
        description="(mean success rate of the stage's evaluations, how many there were); None: "
        "the suite has no success signal or the stage no evaluation",
    )
    training_success: tuple[int, int] | None = Field(
        default=None,
        description="(training episodes that succeeded, training episodes that ended) in the "
        "stage; None: the run's train records count no successes",
    )
    posthoc_success: dict[str, tuple[int, int]] = Field(
        default_factory=dict,
        description="per post hoc protocol (`cac-explain evaluate`: stochastic, held-out), "
        "(episodes that succeeded, episodes played) at the stage's checkpoints; empty where none "
        "was evaluated",
    )


def _as_run(run: Run | str | os.PathLike[str]) -> Run:
    from cac_explain.runs import Run, open_run

    return run if isinstance(run, Run) else open_run(run)


def weight_matrix(run: Run) -> tuple[np.ndarray, np.ndarray]:
    """The timeline's steps (n,) and weights (n, actions), in ``run.action_names`` order."""
    timeline = run.timeline
    columns = [f"weights[{name}]" for name in run.action_names]
    return timeline["step"].to_numpy(dtype=np.int64), timeline[columns].to_numpy(dtype=float)


def weight_noise(run: Run) -> tuple[np.ndarray, float] | None:
    """Each interval's sampling standard deviation of each weight (n, actions), from its
    bootstrap interval as ``(hi - lo) / (2 z)``, and the intervals' level; NaN where an interval
    has none. None when the run recorded no intervals at all."""
    timeline = run.timeline
    lo = [f"weights_lo[{name}]" for name in run.action_names]
    hi = [f"weights_hi[{name}]" for name in run.action_names]
    if not set(lo + hi) <= set(timeline.columns) or "ci_level" not in timeline:
        return None
    levels = pd.to_numeric(timeline["ci_level"], errors="coerce").dropna().unique()
    if len(levels) != 1 or not 0 < levels[0] < 1:
        return None
    level = float(levels[0])
    z = NormalDist().inv_cdf(0.5 + level / 2)
    width = timeline[hi].to_numpy(dtype=float) - timeline[lo].to_numpy(dtype=float)
    return width / (2 * z), level


def _mean_and_se(weights: np.ndarray, sd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A stage's mean weights, and their standard errors under the intervals' sampling noise
    (independent causal steps: each uses fresh transitions)."""
    known = np.isfinite(sd)
    count = known.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        se = np.sqrt(np.where(known, sd**2, 0.0).sum(axis=0)) / count
    return weights.mean(axis=0), np.where(count > 0, se, np.nan)


def significant_boundaries(
    weights: np.ndarray, sd: np.ndarray, change_points: list[int], alpha: float = BOUNDARY_ALPHA
) -> list[int]:
    """The change points whose shift sampling noise cannot explain.

    At each boundary between stages A and B, each weight's shift ``mean_B - mean_A`` is compared
    with its standard error ``sqrt(se_A^2 + se_B^2)`` (``_mean_and_se``); the boundary stands if
    some dimension's |z| exceeds the two-sided critical value at ``alpha``, Bonferroni-corrected
    over the dimensions and the boundaries first proposed. The weakest failing boundary is
    removed and the stages around it merged, until every boundary left stands. A boundary next
    to a stage without intervals cannot be tested and stays."""
    points = list(change_points)
    if not points:
        return points
    tests = weights.shape[1] * len(points)
    critical = NormalDist().inv_cdf(1 - alpha / (2 * tests))
    while points:
        bounds = [0, *points, len(weights)]
        stats = [_mean_and_se(weights[a:b], sd[a:b]) for a, b in itertools.pairwise(bounds)]
        z_scores = []
        for (mean_a, se_a), (mean_b, se_b) in itertools.pairwise(stats):
            with np.errstate(invalid="ignore", divide="ignore"):
                z = np.abs(mean_b - mean_a) / np.sqrt(se_a**2 + se_b**2)
            z_scores.append(np.inf if not np.isfinite(z).any() else float(np.nanmax(z)))
        weakest = int(np.argmin(z_scores))
        if z_scores[weakest] >= critical:
            return points
        del points[weakest]
    return points


def _first_window_start(run: Run, steps: np.ndarray) -> int:
    interval = run.causal_interval
    if interval is None:
        interval = int(np.median(np.diff(steps))) if len(steps) > 1 else int(steps[0])
    return max(0, int(steps[0]) - interval)


def signal_label(signal: str) -> str:
    """How a progress signal reads in a sentence: ``reward_components[grasp_success]`` ->
    ``grasp success``."""
    if signal == SUCCESS_SIGNAL:
        return "success rate"
    if signal == RETURN_SIGNAL:
        return "return"
    if signal.startswith(REWARD_COMPONENT_PREFIX):
        # A task's own term ("near_object"), named as one: the name alone does not say what it
        # is (unless it says so itself: "in_place_reward").
        name = signal[len(REWARD_COMPONENT_PREFIX) : -1].replace("_", " ")
        return name if name.endswith("reward") else f"{name} (reward term)"
    return signal.replace("_", " ")


def format_step(step: int) -> str:
    """12000 -> 12k, 1500000 -> 1.5M: step counts as a paper writes them."""
    if abs(step) >= 1_000_000:
        return f"{step / 1_000_000:.3g}M"
    if abs(step) >= 1_000:
        return f"{step / 1_000:.3g}k"
    return str(step)


def format_value(value: float) -> str:
    """Two decimals for weights and rates, whole numbers for returns."""
    if abs(value) >= 10:
        return f"{value:.0f}"
    text = f"{value:.2f}"
    return text[:-1] if text.endswith("0") else text


def progress_signals(metrics: pd.DataFrame) -> list[str]:
    """The evaluation columns that measure task progress, success first."""
    signals = [SUCCESS_SIGNAL] if SUCCESS_SIGNAL in metrics else []
    signals += sorted(c for c in metrics.columns if c.startswith(REWARD_COMPONENT_PREFIX))
    if RETURN_SIGNAL in metrics:
        signals.append(RETURN_SIGNAL)
    return [s for s in signals if pd.to_numeric(metrics[s], errors="coerce").notna().any()]


def _stage_progress(
    metrics: pd.DataFrame, signals: list[str], start_step: int, end_step: int
) -> dict[str, tuple[float, float]]:
    progress: dict[str, tuple[float, float]] = {}
    for signal in signals:
        series = pd.to_numeric(metrics[signal], errors="coerce")
        known = metrics.loc[series.notna(), "step"].to_numpy()
        values = series.dropna().to_numpy(dtype=float)
        before = np.flatnonzero(known <= start_step)
        inside = np.flatnonzero((known > start_step) & (known <= end_step))
        if len(inside) == 0 and len(before) == 0:
            continue
        first = before[-1] if len(before) else inside[0]
        last = inside[-1] if len(inside) else first
        progress[signal] = (float(values[first]), float(values[last]))
    return progress


def _stage_means(
    metrics: pd.DataFrame, signals: list[str], start_step: int, end_step: int
) -> dict[str, float]:
    """Each signal's mean over the stage's evaluations: what the stage did, not two of them."""
    inside = metrics[(metrics["step"] > start_step) & (metrics["step"] <= end_step)]
    means = {}
    for signal in signals:
        values = pd.to_numeric(inside[signal], errors="coerce").dropna()
        if len(values):
            means[signal] = float(values.mean())
    return means


def _first_values(metrics: pd.DataFrame, signals: list[str]) -> dict[str, float]:
    """Each signal at the run's first evaluation that has it: the first stage's baseline."""
    first = {}
    for signal in signals:
        values = pd.to_numeric(metrics[signal], errors="coerce").dropna()
        if len(values):
            first[signal] = float(values.iloc[0])
    return first


def _evaluation_success(
    metrics: pd.DataFrame, start_step: int, end_step: int
) -> tuple[float, int] | None:
    if SUCCESS_SIGNAL not in metrics:
        return None
    inside = metrics[(metrics["step"] > start_step) & (metrics["step"] <= end_step)]
    rates = pd.to_numeric(inside[SUCCESS_SIGNAL], errors="coerce").dropna()
    return (float(rates.mean()), len(rates)) if len(rates) else None


def _posthoc_success(
    counts: pd.DataFrame, start_step: int, end_step: int
) -> dict[str, tuple[int, int]]:
    """Per post hoc protocol, (succeeded, played) over the checkpoints in (start, end]
    (`Run.posthoc_checkpoints`)."""
    inside = counts[(counts["step"] > start_step) & (counts["step"] <= end_step)]
    inside = inside.dropna(subset=["successes"])
    return {
        str(protocol): (int(rows["successes"].sum()), int(rows["episodes"].sum()))
        for protocol, rows in inside.groupby("protocol")
    }


def _training_success(
    episodes: pd.DataFrame, start_step: int, end_step: int
) -> tuple[int, int] | None:
    inside = episodes[(episodes["step"] > start_step) & (episodes["step"] <= end_step)]
    if inside.empty:
        return None
    return int(inside["successes"].sum()), int(inside["episodes"].sum())


def _signal_ranges(metrics: pd.DataFrame, signals: list[str]) -> dict[str, float]:
    ranges = {}
    for signal in signals:
        series = pd.to_numeric(metrics[signal], errors="coerce").dropna()
        ranges[signal] = float(series.max() - series.min())
    return ranges


def _rates(metrics: pd.DataFrame, signals: list[str]) -> set[str]:
    """The signals that are rates: those whose every value lies in [0, 1]."""
    return {
        signal
        for signal in signals
        if pd.to_numeric(metrics[signal], errors="coerce").dropna().between(0.0, 1.0).all()
    }


def _weights_not_applied(run: Run) -> bool:
    """Every causal step says its weights were not applied (SAC, TD3, imports computed post
    hoc); an ACE import says nothing and was applied in ACE's training."""
    timeline = run.timeline
    if "applied" not in timeline or timeline["applied"].isna().any():
        return False
    return not timeline["applied"].astype(bool).any()


def _weight_clause(
    changes: dict[str, tuple[float, float]], dominant: list[str], uncertainty: dict[str, float]
) -> str:
    moved = sorted(
        (
            name
            for name, (before, after) in changes.items()
            if abs(after - before) >= MIN_WEIGHT_CHANGE
        ),
        key=lambda name: -abs(changes[name][1] - changes[name][0]),
    )[:MAX_DIMENSIONS_IN_SENTENCE]
    if not moved:
        favoured = f" ({', '.join(dominant)} highest)" if dominant else ""
        return f"weights steady{favoured}"
    parts = []
    for name in moved:
        before, after = changes[name]
        direction = "up" if after > before else "down"
        text = f"{name} {direction} {format_value(before)} -> {format_value(after)}"
        if name in uncertainty:
            text += f" (±{uncertainty[name]:.2f})"
        parts.append(text)
    return ", ".join(parts)


def _success_clause(
    evaluation: tuple[float, int] | None,
    evaluation_before: tuple[float, int] | None,
    training: tuple[int, int] | None,
    posthoc: dict[str, tuple[int, int]] | None = None,
) -> str | None:
    """The stage's success over all its evaluations, training episodes and post hoc episodes,
    not at its ends; each named by its signal."""
    parts = []
    if evaluation is not None:
        rate, count = evaluation
        text = (
            f"evaluation success (deterministic policy) averaged {format_value(rate)} over "
            f"{count} evaluation"
        )
        text += "s" if count != 1 else ""
        if evaluation_before is not None:
            text += f" ({format_value(evaluation_before[0])} in the stage before)"
        parts.append(text)
    if training is not None:
        succeeded, ended = training
        parts.append(f"{succeeded} of {ended} training episodes succeeded")
    said = []
    if posthoc and "stochastic" in posthoc:
        succeeded, played = posthoc["stochastic"]
        said.append(f"the stochastic policy succeeded in {succeeded} of {played} episodes")
    if posthoc and "held-out" in posthoc:
        succeeded, played = posthoc["held-out"]
        verb = "" if said else " succeeded"
        said.append(
            f"the deterministic policy{verb} in {succeeded} of {played} on held-out configurations"
        )
    if said:
        parts.append("post hoc " + " and ".join(said))
    return ", ".join(parts) or None


def _progress_clause(
    means: dict[str, float],
    baseline: dict[str, float],
    baseline_name: str,
    ranges: dict[str, float],
    rates: set[str],
) -> str | None:
    """The signal other than success whose stage mean moved most, for its range, from its
    baseline (the stage before's mean, or the first evaluation for the first stage). Means, as
    for success: under a fixed task configuration an evaluation is one episode, and two of
    them (a stage's ends) rise from 0 to 1 in a stage that hardly ever succeeded."""
    compared = [s for s in means if s in baseline and s != SUCCESS_SIGNAL]

    def share(signal: str) -> float:
        moved = abs(means[signal] - baseline[signal])
        if signal in rates and moved < MIN_RATE_CHANGE:
            return 0.0
        return moved / ranges[signal] if ranges[signal] > 0 else 0.0

    others = [s for s in compared if share(s) >= MIN_PROGRESS_SHARE]
    components = [s for s in others if s.startswith(REWARD_COMPONENT_PREFIX)]
    # A named reward component says more than the return it sums into.
    candidates = components or others
    if not candidates:
        return None
    signal = max(candidates, key=share)
    return (
        f"{signal_label(signal)} averaged {format_value(means[signal])} "
        f"({format_value(baseline[signal])} {baseline_name})"
    )


def _sentence(
    start_step: int,
    end_step: int,
    changes: dict[str, tuple[float, float]],
    dominant: list[str],
    uncertainty: dict[str, float],
    success: str | None,
    progress: str | None,
    *,
    tested: bool,
    not_applied: bool,
) -> str:
    span = f"{format_step(start_step)}-{format_step(end_step)} steps"
    if not_applied:
        span += " (weights recorded, not applied)"
    weights = _weight_clause(changes, dominant, uncertainty)
    if not tested and not weights.startswith("weights steady"):
        weights += " (untested against noise: the run recorded no intervals)"
    sentence = f"{span}: {weights}"
    clauses = [c for c in (success, progress) if c]
    if clauses:
        sentence += " while " + " and ".join(clauses)
    return sentence


def weight_change_points(
    weights: np.ndarray,
    *,
    max_stages: int = 6,
    min_intervals: int | None = None,
    penalty: float | None = None,
) -> list[int]:
    """Rows of a weight timeline (intervals x actions) where a stage starts, as `detect_stages`
    cuts it before the significance test (see there for the arguments)."""
    if min_intervals is None:
        min_intervals = max(2, len(weights) // 20)
    return find_change_points(
        weights,
        max_segments=max_stages,
        min_size=min_intervals,
        penalty=penalty,
        min_shift=MIN_WEIGHT_CHANGE,
    )


def detect_stages(
    run: Run | str | os.PathLike[str],
    *,
    max_stages: int = 6,
    min_intervals: int | None = None,
    penalty: float | None = None,
) -> list[Stage]:
    """The training stages of ``run`` (a Run or a run directory), in step order.

    ``min_intervals`` (default: 2, or a twentieth of the timeline if longer) is the fewest causal
    intervals a stage spans, so one noisy causal step cannot make a stage of its own;
    ``max_stages`` caps how many stages a timeline is cut into; ``penalty`` overrides the BIC
    penalty per change point (in units of the noise variance). An empty timeline has no stages.
    """
    run = _as_run(run)
    steps, weights = weight_matrix(run)
    if len(steps) == 0:
        return []
    change_points = weight_change_points(
        weights, max_stages=max_stages, min_intervals=min_intervals, penalty=penalty
    )
    noise = weight_noise(run)
    if noise is not None:
        change_points = significant_boundaries(weights, noise[0], change_points)
    bounds = [0, *change_points, len(steps)]

    metrics = run.metrics
    signals = progress_signals(metrics) if len(metrics) else []
    ranges = _signal_ranges(metrics, signals)
    rates = _rates(metrics, signals)
    not_applied = _weights_not_applied(run)
    names = run.action_names
    # Before its first causal step the agent weighs every dimension alike, at the average weight
    # (1 for the softmax * dim_A transform).
    previous_means = np.full(len(names), float(np.mean(weights)))
    previous_se = np.zeros(len(names))
    start_step = _first_window_start(run, steps)
    episodes = run.training_episodes()
    posthoc_counts = run.posthoc_checkpoints
    evaluation_before = None
    means_before, baseline_name = _first_values(metrics, signals), "at the first evaluation"

    stages = []
    for first, stop in itertools.pairwise(bounds):
        weight_means = weights[first:stop].mean(axis=0)
        uncertainty: dict[str, float] = {}
        if noise is not None:
            _, se = _mean_and_se(weights[first:stop], noise[0][first:stop])
            half_width = NormalDist().inv_cdf(0.5 + noise[1] / 2) * np.sqrt(se**2 + previous_se**2)
            uncertainty = {
                name: float(value)
                for name, value in zip(names, half_width, strict=True)
                if np.isfinite(value)
            }
            previous_se = se
        end_step = int(steps[stop - 1])
        average = float(weight_means.mean())
        dominant = [
            names[i]
            for i in np.argsort(-weight_means, kind="stable")
            if weight_means[i] > average + DOMINANCE_MARGIN
        ]
        changes = {
            name: (float(before), float(after))
            for name, before, after in zip(names, previous_means, weight_means, strict=True)
        }
        progress = _stage_progress(metrics, signals, start_step, end_step) if signals else {}
        signal_means = _stage_means(metrics, signals, start_step, end_step) if signals else {}
        evaluation = _evaluation_success(metrics, start_step, end_step) if signals else None
        training = _training_success(episodes, start_step, end_step)
        posthoc = _posthoc_success(posthoc_counts, start_step, end_step)
        stages.append(
            Stage(
                index=len(stages),
                start_step=start_step,
                end_step=end_step,
                mean_weights={
                    name: float(value) for name, value in zip(names, weight_means, strict=True)
                },
                changes=changes,
                dominant=dominant,
                progress=progress,
                sentence=_sentence(
                    start_step,
                    end_step,
                    changes,
                    dominant,
                    uncertainty,
                    _success_clause(evaluation, evaluation_before, training, posthoc),
                    _progress_clause(signal_means, means_before, baseline_name, ranges, rates),
                    tested=noise is not None,
                    not_applied=not_applied,
                ),
                change_uncertainty=uncertainty,
                evaluation_success=evaluation,
                training_success=training,
                posthoc_success=posthoc,
            )
        )
        previous_means = weight_means
        evaluation_before = evaluation
        if signal_means:
            means_before, baseline_name = signal_means, "in the stage before"
        elif baseline_name == "in the stage before":  # a stage without evaluations
            baseline_name = "in an earlier stage"
        start_step = end_step
    return stages


def describe_stages(run: Run | str | os.PathLike[str], **options: Any) -> list[str]:
    """One sentence per stage (``detect_stages`` with the same options)."""
    return [stage.sentence for stage in detect_stages(run, **options)]
