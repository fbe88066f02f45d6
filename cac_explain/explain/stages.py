"""Training stages: spans of the causal-weight timeline where the weight vector holds steady.

``detect_stages(run)`` splits the timeline at change points of the weight vector (see
``changepoints``) and describes each stage by its mean weights, what changed against the stage
before, the dimensions it favours, and what the task's progress signals (success rate, reward
components, return) did meanwhile, read from the evaluation records, and how many of the stage's
training episodes succeeded, read from the train records. Where the run fits its reward's terms
(at its causal steps, or post hoc at its checkpoints), a dimension whose weight moved is said
together with the terms whose coefficients for it moved with it (``term_changes``).
"""

from __future__ import annotations

import itertools
import os
from statistics import NormalDist
from typing import TYPE_CHECKING, Any, Literal, NamedTuple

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
# Where a run has both, the fits on D_c at its causal steps speak for its training over the post
# hoc fits on a checkpoint's own rollouts (docs/causal.md, "Where the terms come from").
TERM_SOURCES = ("training", "post hoc")
SUCCESS_SIGNAL = "success_rate"
RETURN_SIGNAL = "mean_return"
REWARD_COMPONENT_PREFIX = "reward_components["


TermVerdict = Literal["with", "against", "within noise", "untested"]


class TermChange(ExplainResult):
    """How one reward term's coefficient for one action dimension changed from the stage before
    to this one, for a dimension the stage's sentence names (docs/export.md, "Reward terms in
    the sentences")."""

    dimension: str = Field(description="the action dimension whose weight the sentence names")
    term: str = Field(description="the reward term (run.json's reward_terms names)")
    source: Literal["training", "post hoc"] = Field(
        description="the fits compared: on D_c at the causal steps, or on checkpoints' rollouts"
    )
    before: float = Field(
        description="the term's mean coefficient for the dimension over the stage before's fits "
        "(the first stage: 0, the row of the uniform weights it is compared with)"
    )
    after: float = Field(description="its mean coefficient over this stage's fits")
    fits: tuple[int, int] = Field(description="(fits in the stage before, fits in this stage)")
    half_width: float | None = Field(
        description="half-width of the change's interval at the fits' bootstrap level, "
        "Bonferroni-corrected over the stage's tested (dimension, term) pairs; None: the fits "
        "recorded no intervals"
    )
    verdict: TermVerdict = Field(
        description="'with': the change's interval excludes 0 and it has the sign of the "
        "weight's change; 'against': excludes 0, the other sign; 'within noise': includes 0; "
        "'untested': no interval"
    )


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
    against the run's first evaluation), not ``progress``'s two ends. ``term_changes`` holds, for
    the dimensions the sentence names, how each reward term's coefficient for them changed
    (`TermChange`), which the sentence says where the run fitted its terms.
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
    term_changes: list[TermChange] = Field(
        default_factory=list,
        description="per dimension the sentence names and per reward term fitted in this stage "
        "and the one before, the change of the term's coefficient for it; empty where the run "
        "has no term fits there",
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


def _named_dimensions(changes: dict[str, tuple[float, float]]) -> list[str]:
    """The dimensions a sentence names: those whose weight moved by at least
    MIN_WEIGHT_CHANGE, the largest moves first, at most MAX_DIMENSIONS_IN_SENTENCE."""
    return sorted(
        (
            name
            for name, (before, after) in changes.items()
            if abs(after - before) >= MIN_WEIGHT_CHANGE
        ),
        key=lambda name: -abs(changes[name][1] - changes[name][0]),
    )[:MAX_DIMENSIONS_IN_SENTENCE]


def term_fit_frame(run: Run) -> pd.DataFrame:
    """`Run.term_weights` with each fit's `ci_level`, the level of its bootstrap intervals (NaN
    where it recorded none), placed after `coefficient_hi`."""
    from cac_explain.runs.posthoc import term_fit_records

    frame = run.term_weights
    levels: dict[tuple[str, int], Any] = {}
    timeline = run.timeline
    if "ci_level" in timeline:
        levels.update(
            (("training", int(step)), level)
            for step, level in zip(timeline["step"], timeline["ci_level"], strict=True)
        )
    levels.update(
        (("post hoc", int(stored["step"])), stored["fit"].get("ci_level"))
        for stored in term_fit_records(run.path)
    )
    keys = zip(frame["source"], frame["step"], strict=True)
    column = pd.to_numeric(
        pd.Series([levels.get((source, int(step))) for source, step in keys], dtype=object),
        errors="coerce",
    ).astype("float64")
    frame.insert(frame.columns.get_loc("coefficient_hi") + 1, "ci_level", column.to_numpy())
    return frame


def _fits_in(fits: pd.DataFrame, start_step: int, end_step: int) -> pd.DataFrame:
    return fits[(fits["step"] > start_step) & (fits["step"] <= end_step)]


class _Fits(NamedTuple):
    """A term's fits for one dimension in one stage."""

    mean: float
    se: float  # NaN where some fit recorded no interval
    count: int
    level: float | None  # their one interval level; None where they have none or several


def _coefficient_fits(rows: pd.DataFrame) -> _Fits:
    """The mean coefficient of ``rows`` and its standard error from their intervals, as
    `_mean_and_se` reads the weights': ``sd = (hi - lo) / (2 z)`` per fit, independent fits."""
    values = rows["coefficient"].to_numpy(dtype=float)
    levels = rows["ci_level"].unique()
    if len(levels) != 1 or not 0 < levels[0] < 1:  # NaN fails the comparison too
        return _Fits(float(values.mean()), float("nan"), len(values), None)
    level = float(levels[0])
    z = NormalDist().inv_cdf(0.5 + level / 2)
    sd = (rows["coefficient_hi"] - rows["coefficient_lo"]).to_numpy(dtype=float) / (2 * z)
    se = float(np.sqrt(np.sum(sd**2)) / len(sd))  # NaN where an interval is missing
    return _Fits(float(values.mean()), se, len(values), level)


def _term_changes(
    fits: pd.DataFrame,
    span: tuple[int, int],
    previous_span: tuple[int, int] | None,
    changes: dict[str, tuple[float, float]],
) -> list[TermChange]:
    """The change of each term's coefficient for each dimension the sentence names, between the
    stage's fits in ``span`` and the stage before's in ``previous_span`` (None: the first stage,
    compared with 0 as its weights are with the uniform ones), from the first source of
    TERM_SOURCES with fits in both. The test: the change's interval at the fits' level,
    Bonferroni-corrected over the (dimension, term) pairs tested here, excludes 0."""
    named = _named_dimensions(changes)
    if not named:
        return []
    for source in TERM_SOURCES:
        of_source = fits[fits["source"] == source]
        inside = _fits_in(of_source, *span)
        before = None if previous_span is None else _fits_in(of_source, *previous_span)
        if not inside.empty and (before is None or not before.empty):
            break
    else:  # no source has fits in both stages
        return []
    measured: list[tuple[str, str, _Fits, _Fits]] = []
    for dimension in named:
        for term in dict.fromkeys(inside["term"]):
            after = _coefficient_fits(
                inside[(inside["term"] == term) & (inside["dimension"] == dimension)]
            )
            if before is None:
                measured.append((dimension, term, _Fits(0.0, 0.0, 0, after.level), after))
                continue
            earlier = before[(before["term"] == term) & (before["dimension"] == dimension)]
            if not earlier.empty:
                measured.append((dimension, term, _coefficient_fits(earlier), after))

    def testable(prior: _Fits, after: _Fits) -> bool:
        both = np.isfinite(prior.se) and np.isfinite(after.se)
        return both and after.level is not None and prior.level == after.level

    tests = sum(testable(prior, after) for _, _, prior, after in measured)
    result = []
    for dimension, term, prior, after in measured:
        half_width, verdict = None, "untested"
        if testable(prior, after):
            critical = NormalDist().inv_cdf(1 - (1 - after.level) / (2 * tests))
            half_width = float(critical * np.hypot(prior.se, after.se))
            change = after.mean - prior.mean
            weight_change = changes[dimension][1] - changes[dimension][0]
            if abs(change) <= half_width:
                verdict = "within noise"
            else:
                verdict = "with" if change * weight_change > 0 else "against"
        result.append(
            TermChange(dimension=dimension, term=term, source=source, before=prior.mean,
                       after=after.mean, fits=(prior.count, after.count),
                       half_width=half_width, verdict=verdict)
        )  # fmt: skip
    return result


def _coefficient_text(change: TermChange) -> str:
    """``before -> after (±h)`` to two significant digits of the change (at least two
    decimals, at most four)."""
    moved = abs(change.after - change.before)
    digits = 2 if moved == 0 else int(min(4, max(2, 1 - np.floor(np.log10(moved)))))
    return (
        f"{change.before:.{digits}f} -> {change.after:.{digits}f} (±{change.half_width:.{digits}f})"
    )


def _term_clause(term_changes: list[TermChange]) -> str | None:
    """What the terms' coefficients for one dimension did, for its part of the sentence: those
    that moved with its weight, the clearest first ("with grasp_reward's coefficient 0.00 ->
    0.50 (±0.01)"), then those that moved the other way and those within noise; None where no
    term was tested."""
    tested = [c for c in term_changes if c.verdict != "untested"]
    if not tested:
        return None

    def clearest(group: str) -> list[TermChange]:
        chosen = [c for c in tested if c.verdict == group]
        # A moved term's change exceeds its half-width, so only a zero width (every resample
        # gave the same coefficient) leaves nothing to divide by: clearest of all.
        return sorted(
            chosen,
            key=lambda c: -abs(c.after - c.before) / c.half_width if c.half_width else -np.inf,
        )

    coefficient = "post hoc coefficient" if tested[0].source == "post hoc" else "coefficient"
    moved_with, moved_against = clearest("with"), clearest("against")
    others = [f"{c.term}'s went the other way {_coefficient_text(c)}" for c in moved_against]
    if moved_with:
        first, *rest = moved_with
        lead = " and ".join(
            [f"with {first.term}'s {coefficient} {_coefficient_text(first)}"]
            + [f"{c.term}'s {_coefficient_text(c)}" for c in rest]
        )
        held = [c.term + "'s" for c in tested if c.verdict == "within noise"]
        if held:
            others.append(f"{' and '.join(held)} within noise")
        return ", ".join([lead, *others])
    return ", ".join([f"no term's {coefficient} moved with it beyond noise", *others])


def _uncertainty_text(value: float) -> str:
    """A weight's uncertainty to two decimals, or to two significant digits where two decimals
    would say "±0.00", which reads as no uncertainty at all."""
    if value >= 0.005 or value <= 0 or not np.isfinite(value):
        return f"{value:.2f}"
    return f"{value:.{int(min(6, 1 - np.floor(np.log10(value))))}f}"


def _weight_clause(
    changes: dict[str, tuple[float, float]],
    dominant: list[str],
    uncertainty: dict[str, float],
    term_changes: list[TermChange],
) -> str:
    moved = _named_dimensions(changes)
    if not moved:
        favoured = f" ({', '.join(dominant)} highest)" if dominant else ""
        return f"weights steady{favoured}"
    parts, said_terms = [], False
    for name in moved:
        before, after = changes[name]
        direction = "up" if after > before else "down"
        text = f"{name} {direction} {format_value(before)} -> {format_value(after)}"
        if name in uncertainty:
            text += f" (±{_uncertainty_text(uncertainty[name])})"
        terms = _term_clause([c for c in term_changes if c.dimension == name])
        if terms is not None:
            text += f", {terms}"
            said_terms = True
        parts.append(text)
    # A dimension's terms are listed with commas: dimensions are then told apart by semicolons.
    return ("; " if said_terms else ", ").join(parts)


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
    term_changes: list[TermChange],
) -> str:
    span = f"{format_step(start_step)}-{format_step(end_step)} steps"
    if not_applied:
        span += " (weights recorded, not applied)"
    weights = _weight_clause(changes, dominant, uncertainty, term_changes)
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
    term_fits = term_fit_frame(run)
    term_fits = term_fits[np.isfinite(term_fits["coefficient"].to_numpy(dtype=float))]
    previous_span: tuple[int, int] | None = None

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
        term_changes = _term_changes(term_fits, (start_step, end_step), previous_span, changes)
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
                    term_changes=term_changes,
                ),
                change_uncertainty=uncertainty,
                evaluation_success=evaluation,
                training_success=training,
                posthoc_success=posthoc,
                term_changes=term_changes,
            )
        )
        previous_means = weight_means
        evaluation_before = evaluation
        if signal_means:
            means_before, baseline_name = signal_means, "in the stage before"
        elif baseline_name == "in the stage before":  # a stage without evaluations
            baseline_name = "in an earlier stage"
        previous_span = (start_step, end_step)
        start_step = end_step
    return stages


def describe_stages(run: Run | str | os.PathLike[str], **options: Any) -> list[str]:
    """One sentence per stage (``detect_stages`` with the same options)."""
    return [stage.sentence for stage in detect_stages(run, **options)]
