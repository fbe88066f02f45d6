"""Do the weights say which dimensions matter? The interventional check at every stage, over seeds.

One `intervention_check` says, for one checkpoint, whether the stage's weights rank the action
dimensions as perturbing them changes the return (Spearman's rho between the weights and
|effect on return|). With 4 dimensions one rho is nearly noise (the smallest two-sided p is
1/12), so a group (the runs of one task and variant, one per seed) is checked at the start of
every stage its mean timeline has (`groups.group_stages`), in every seed, and the rhos of those
(seed, stage) pairs are aggregated: their mean with a percentile bootstrap interval over pairs,
the share of pairs with rho > 0, and, where two or more seeds have a rho, a second interval with
whole seeds resampled (the stages of one seed share its policy's history, so pairs are not
independent draws; the pair interval alone is too narrow when seeds disagree). The reading
claims a direction only where both intervals exclude zero.

Each check is stored in its run (`<run>/checks/`, one JSON file per checkpoint and settings, written
atomically), so a study ships with its checks and a server shows them without running them again.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

import numpy as np
from pydantic import Field, computed_field

from cac_explain.explain.intervention import InterventionResult, intervention_check
from cac_explain.explain.schema import ExplainResult
from cac_explain.runs.atomic import write_bytes
from cac_explain.runs.layout import CHECKS_DIR

if TYPE_CHECKING:
    from cac_explain.runs import Run

# The settings of a stage check: the dashboard's defaults (`cac-explain intervene`'s too).
STAGE_CHECK_EPISODES = 10
STAGE_CHECK_NOISE_SCALE = 1.0
STAGE_CHECK_SEED = 0
AGGREGATE_RESAMPLES = 2000
AGGREGATE_CONFIDENCE = 0.95
ZERO_TOLERANCE = 1e-9


def check_name(
    step: int, episodes: int, noise_scale: float, seed: int, max_steps: int | None
) -> str:
    """The file name of a stored check: its checkpoint and every setting that changes it."""
    limit = "" if max_steps is None else f"-max{max_steps}"
    return f"intervention-{step:09d}-ep{episodes}-ns{noise_scale:g}-seed{seed}{limit}.json"


def save_check(
    run_path: str | os.PathLike[str],
    result: InterventionResult,
    max_episode_steps: int | None = None,
) -> Path:
    """Store a check in its run (atomically: a reader sees the whole file or none);
    `max_episode_steps` is the episode cut it was asked for (None: the task's own limit)."""
    settings = result.settings
    directory = Path(run_path) / CHECKS_DIR
    directory.mkdir(exist_ok=True)
    name = check_name(
        result.step,
        settings.episodes,
        settings.noise_scale,
        settings.seed,
        max_episode_steps,
    )
    write_bytes(directory / name, (json.dumps(result.to_record()) + "\n").encode())
    return directory / name


def stored_check(
    run_path: str | os.PathLike[str],
    step: int,
    *,
    episodes: int = STAGE_CHECK_EPISODES,
    noise_scale: float = STAGE_CHECK_NOISE_SCALE,
    seed: int = STAGE_CHECK_SEED,
    max_episode_steps: int | None = None,
) -> InterventionResult | None:
    """The stored check of `step` with these settings, or None (also for a torn or foreign
    file: the check is simply run again)."""
    name = check_name(step, episodes, noise_scale, seed, max_episode_steps)
    path = Path(run_path) / CHECKS_DIR / name
    try:
        result = InterventionResult.model_validate_json(path.read_bytes())
    except (FileNotFoundError, NotADirectoryError, ValueError):
        return None
    return result if result.step == step else None


class StageSpan(Protocol):
    """A stage as the checks need it: a run's (`stages.Stage`) or a group's (`GroupStage`)."""

    @property
    def start_step(self) -> int: ...

    @property
    def end_step(self) -> int: ...


@dataclass(frozen=True)
class StageCheckRun:
    """What choosing and finding a run's stage checks needs: arrays and a path, so a server
    builds it from a snapshot without touching a `Run` that its watcher refreshes."""

    run_id: str
    seed: int | None
    path: Path
    checkpoint_steps: tuple[int, ...]
    timeline_steps: tuple[int, ...]

    @classmethod
    def of(cls, run: Run, run_id: str | None = None) -> StageCheckRun:
        return cls(
            run_id=run_id or run.path.name,
            seed=run.seed,
            path=Path(run.path),
            checkpoint_steps=tuple(int(step) for step, _ in run.checkpoints),
            timeline_steps=tuple(int(record["step"]) for record in run.records("timeline")),
        )


def stage_checkpoints(run: StageCheckRun, stages: Sequence[StageSpan]) -> list[int | None]:
    """For each stage, the checkpoint whose check asks about that stage's weights: the first
    checkpoint after the stage's first causal step (the check reads the timeline record at or
    before its step) and not after the stage's end; None where the stage holds none."""
    checkpoints = sorted(run.checkpoint_steps)
    timeline_steps = sorted(run.timeline_steps)
    chosen: list[int | None] = []
    for stage in stages:
        first_record = next((s for s in timeline_steps if s > stage.start_step), None)
        if first_record is None:
            chosen.append(None)
            continue
        inside = [s for s in checkpoints if first_record <= s <= stage.end_step]
        chosen.append(inside[0] if inside else None)
    return chosen


class StagePair(ExplainResult):
    """One (seed, stage) pair: the check of that seed's checkpoint at that stage's start."""

    run_id: str
    seed: int | None
    stage: int = Field(description="index into the stages checked")
    checkpoint: int
    rho: float | None = Field(
        description="Spearman rho, weights vs |effect on return| (null: weights or effects "
        "constant, no rank correlation)"
    )
    p_value: float | None
    weights_applied: bool | None = Field(
        None, description="CAC applies its weights; SAC and TD3 only record them"
    )


class StageChecks(ExplainResult):
    """The stage checks of a group's (or one run's) (seed, stage) pairs, aggregated: the
    interventional checks stored at the start of each stage (`cac-explain stage-checks`)."""

    pairs: list[StagePair]
    expected: int = Field(description="(seed, stage) pairs with a checkpoint to check")
    mean_rho: float | None
    ci: tuple[float, float] | None = Field(
        description="percentile bootstrap interval of the mean rho over the pairs with a rho"
    )
    seed_ci: tuple[float, float] | None = Field(
        None,
        description="percentile bootstrap interval of the mean rho with whole seeds resampled "
        "(each draw: seeds with replacement, the mean over all their pairs with a rho); null "
        "with fewer than two seeds that have a rho",
    )
    seeds: int = Field(0, description="seeds with at least one pair with a rho")
    positive: int = Field(description="pairs with rho > 0")
    confidence: float
    weights_applied: bool | None

    @computed_field
    @property
    def done(self) -> int:
        return len(self.pairs)

    @computed_field
    @property
    def seed_interval(self) -> str | None:
        """What ``seed_ci`` is: the seeds' range below ``MIN_SEEDS_FOR_CI`` seeds (a bootstrap
        over three seeds returns about their extremes), else a confidence interval."""
        from cac_explain.compare.aggregates import interval_name

        return None if self.seed_ci is None else interval_name(self.seeds, self.confidence)

    @property
    def with_rho(self) -> list[StagePair]:
        return [pair for pair in self.pairs if pair.rho is not None]

    @computed_field
    @property
    def sentence(self) -> str:
        done = len(self.pairs)
        if self.mean_rho is None or self.ci is None:
            if done and done == self.expected:
                return (
                    f"{done} of {self.expected} (seed, stage) checks done; none has a rank "
                    "correlation (constant weights or effects)"
                )
            return f"{done} of {self.expected} (seed, stage) checks done; no rank correlation yet"
        low, high = self.ci
        intervals = [self.ci] if self.seed_ci is None else [self.ci, self.seed_ci]
        rated = len(self.with_rho)
        # An interval that touches zero does not exclude it; a mean of rhos that cancel
        # exactly can land a rounding error either side of it.
        reading = (
            "the weights rank dimensions as perturbing them matters"
            if all(lower > ZERO_TOLERANCE for lower, _ in intervals)
            else "the weights rank dimensions against their effect"
            if all(upper < -ZERO_TOLERANCE for _, upper in intervals)
            else "no evidence that the weights rank dimensions by their effect"
        )
        undefined = done - rated
        missing = "" if undefined == 0 else f", {undefined} without a rank correlation"
        partial = "" if done == self.expected else f" ({done} of {self.expected} checks done)"
        over_seeds = ""
        if self.seed_ci is not None:
            seed_low, seed_high = self.seed_ci
            over_seeds = (
                f"; [{seed_low:+.2f}, {seed_high:+.2f}] with the {self.seeds} seeds resampled "
                f"({self.seed_interval})"
            )
        return (
            f"Spearman rho between weights and |effect on return|: mean {self.mean_rho:+.2f}, "
            f"{round(100 * self.confidence)}% CI [{low:+.2f}, {high:+.2f}] over {rated} "
            f"(seed, stage) pairs, {self.positive} of them positive{missing}{partial}"
            f"{over_seeds}: {reading}"
        )


def aggregate(
    pairs: Sequence[StagePair],
    expected: int,
    *,
    resamples: int = AGGREGATE_RESAMPLES,
    confidence: float = AGGREGATE_CONFIDENCE,
    seed: int = 0,
) -> StageChecks:
    """Mean rho over the pairs with a rho and its percentile bootstrap interval (pairs
    resampled with replacement; one pair gives a zero-width interval), and the interval with
    whole seeds (runs) resampled where two or more have a rho. `weights_applied` is the
    pairs' own when they agree."""
    rated = [pair for pair in pairs if pair.rho is not None]
    rhos = np.asarray([pair.rho for pair in rated], dtype=float)
    applied = {pair.weights_applied for pair in pairs}
    tail = (1 - confidence) / 2
    rng = np.random.default_rng(seed)

    def interval(means: np.ndarray) -> tuple[float, float]:
        return float(np.quantile(means, tail)), float(np.quantile(means, 1 - tail))

    mean = ci = seed_ci = None
    if len(rhos):
        mean = float(rhos.mean())
        ci = interval(rhos[rng.integers(0, len(rhos), (resamples, len(rhos)))].mean(axis=1))
    runs = sorted({pair.run_id for pair in rated})
    if len(runs) >= 2:
        sums = np.asarray([sum(p.rho for p in rated if p.run_id == r) for r in runs])
        counts = np.asarray([sum(p.run_id == r for p in rated) for r in runs])
        draws = rng.integers(0, len(runs), (resamples, len(runs)))
        seed_ci = interval(sums[draws].sum(axis=1) / counts[draws].sum(axis=1))
    return StageChecks(
        pairs=list(pairs),
        expected=expected,
        mean_rho=mean,
        ci=ci,
        seed_ci=seed_ci,
        seeds=len(runs),
        positive=int((rhos > 0).sum()),
        confidence=confidence,
        weights_applied=applied.pop() if len(applied) == 1 else None,
    )


def pair_of(result: InterventionResult, run_id: str, seed: int | None, stage: int) -> StagePair:
    """A check's (seed, stage) pair."""
    return StagePair(
        run_id=run_id,
        seed=seed,
        stage=stage,
        checkpoint=result.step,
        rho=result.spearman_rho,
        p_value=result.spearman_p,
        weights_applied=result.weights_applied,
    )


def stage_pairs(
    runs: Sequence[StageCheckRun], stages: Sequence[StageSpan]
) -> tuple[list[tuple[StageCheckRun, int, int]], list[StagePair]]:
    """Every (seed, stage) of a group as (run, stage index, checkpoint), and the pairs whose
    check is stored already."""
    wanted = group_checkpoints(runs, stages)
    done = []
    for run, stage, checkpoint in wanted:
        result = stored_check(run.path, checkpoint)
        if result is not None:
            done.append(pair_of(result, run.run_id, run.seed, stage))
    return wanted, done


def group_checkpoints(
    runs: Sequence[StageCheckRun], stages: Sequence[StageSpan]
) -> list[tuple[StageCheckRun, int, int]]:
    """Every (seed, stage) of a group that has a checkpoint: (run, stage index, checkpoint)."""
    return [
        (run, stage, checkpoint)
        for run in runs
        for stage, checkpoint in enumerate(stage_checkpoints(run, stages))
        if checkpoint is not None
    ]


def check_group(
    runs: Sequence[StageCheckRun],
    stages: Sequence[StageSpan],
    *,
    max_episode_steps: int | None = None,
    progress: Callable[[int, int, str], None] | None = None,
) -> StageChecks:
    """Run (and store) every missing check of the group's (seed, stage) pairs, then aggregate.
    `progress(done, total, what)` is told before each check. `max_episode_steps` cuts the
    episodes short (tests); such checks are stored under their own name."""
    wanted = group_checkpoints(runs, stages)
    pairs: list[StagePair] = []
    for index, (run, stage, checkpoint) in enumerate(wanted):
        result = stored_check(run.path, checkpoint, max_episode_steps=max_episode_steps)
        if result is None:
            if progress is not None:
                what = f"{run.run_id} checkpoint {checkpoint} (stage {stage})"
                progress(index, len(wanted), what)
            result = intervention_check(
                run.path,
                checkpoint,
                episodes=STAGE_CHECK_EPISODES,
                noise_scale=STAGE_CHECK_NOISE_SCALE,
                seed=STAGE_CHECK_SEED,
                max_episode_steps=max_episode_steps,
            )
            save_check(run.path, result, max_episode_steps)
        pairs.append(pair_of(result, run.run_id, run.seed, stage))
    return aggregate(pairs, len(wanted))
