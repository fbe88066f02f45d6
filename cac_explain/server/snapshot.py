"""A served run's data at one moment: an immutable snapshot of its streams, as the API shows them.

Request handlers never touch a ``Run`` directly: ``Run.refresh()`` mutates it, and handlers run in
threads. Each refresh that finds something new builds a ``Snapshot`` (numpy arrays and record
tuples, the records' fields checked against the types the API promises) and swaps it in with one
assignment, so a handler reads a consistent view without a lock.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from cac_explain.explain.stages import Stage, detect_stages, weight_noise
from cac_explain.runs import Run

log = logging.getLogger(__name__)


def _as_float(value: Any) -> float:
    return float("nan") if value is None else float(value)


def _matrix(records: Sequence[dict[str, Any]], field: str, width: int) -> np.ndarray:
    """One row per record; NaN where a record lacks the field (optional coefficients)."""
    matrix = np.full((len(records), width), np.nan)
    for row, record in enumerate(records):
        values = record.get(field)
        if values is not None and len(values) == width:
            matrix[row] = [_as_float(value) for value in values]
    return matrix


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _number_or_none(value: Any) -> float | int | None:
    return value if _is_number(value) else None


# The record fields the API returns, with the JSON type its models promise. The run format
# validates only `step` and the per-dimension lists, so a hand-edited or foreign stream may hold
# anything here; a wrong type is shown as null instead of failing the response (a 500).
_TIMELINE_FIELD_CHECKS: dict[str, Callable[[Any], bool]] = {
    "applied": lambda value: isinstance(value, bool),
    "fallback_reason": lambda value: isinstance(value, str),
    "method": lambda value: isinstance(value, str),
    "n_samples": lambda value: type(value) is int,
    "n_resamples": lambda value: type(value) is int,
    "ci_level": lambda value: _is_number(value) and 0 < value < 1,
}


def _api_timeline_record(record: dict[str, Any]) -> dict[str, Any]:
    checked = {
        key: value if check(value) else None
        for key, check in _TIMELINE_FIELD_CHECKS.items()
        if (value := record.get(key)) is not None
    }
    return {**record, **checked}


def _api_eval_record(record: dict[str, Any]) -> dict[str, Any]:
    components = record.get("reward_components")
    return {
        **record,
        "mean_return": _number_or_none(record.get("mean_return")),
        "success_rate": _number_or_none(record.get("success_rate")),
        "reward_components": {
            str(name): _number_or_none(value) for name, value in components.items()
        }
        if isinstance(components, dict)
        else {},
    }


@dataclass(frozen=True)
class Snapshot:
    """One consistent view of a run, rebuilt only when the run grew."""

    version: int
    timeline_records: tuple[dict[str, Any], ...]
    steps: np.ndarray
    weights: np.ndarray
    weights_lo: np.ndarray  # NaN where no bootstrap interval was recorded
    weights_hi: np.ndarray
    weight_sd: np.ndarray | None  # `explain.stages.weight_noise`: None without intervals
    action_coefficients: np.ndarray
    observation_coefficients: np.ndarray
    eval_records: tuple[dict[str, Any], ...]
    eval_steps: np.ndarray
    checkpoint_steps: tuple[int, ...]
    train_records: tuple[dict[str, Any], ...]
    training_episodes: pd.DataFrame  # `Run.training_episodes()`
    last_train_step: int | None
    stages: tuple[Stage, ...]
    stage_reason: str | None

    @classmethod
    def of(cls, run: Run, version: int) -> Snapshot:
        timeline = tuple(_api_timeline_record(record) for record in run.records("timeline"))
        evaluations = tuple(_api_eval_record(record) for record in run.records("eval"))
        train = run.records("train")
        stages, stage_reason = served_stages(run, len(timeline))
        noise = weight_noise(run) if timeline else None
        return cls(
            version=version,
            timeline_records=timeline,
            steps=np.array([record["step"] for record in timeline], dtype=np.int64),
            weights=_matrix(timeline, "weights", len(run.action_names)),
            weights_lo=_matrix(timeline, "weights_lo", len(run.action_names)),
            weights_hi=_matrix(timeline, "weights_hi", len(run.action_names)),
            weight_sd=None if noise is None else noise[0],
            action_coefficients=_matrix(timeline, "action_coefficients", len(run.action_names)),
            observation_coefficients=_matrix(
                timeline, "observation_coefficients", len(run.observation_names)
            ),
            eval_records=evaluations,
            eval_steps=np.array([record["step"] for record in evaluations], dtype=np.int64),
            checkpoint_steps=tuple(step for step, _ in run.checkpoints),
            train_records=tuple(train),
            training_episodes=run.training_episodes(),
            last_train_step=train[-1]["step"] if train else None,
            stages=tuple(stages),
            stage_reason=stage_reason,
        )

    @property
    def last_step(self) -> int | None:
        lasts = [
            int(steps[-1])
            for steps in (self.steps, self.eval_steps, np.array(self.checkpoint_steps))
            if len(steps)
        ]
        if self.last_train_step is not None:
            lasts.append(self.last_train_step)
        return max(lasts) if lasts else None

    def interval_index(self, step: int) -> int | None:
        index = int(np.searchsorted(self.steps, step))
        return index if index < len(self.steps) and self.steps[index] == step else None

    def nearest_interval_step(self, step: int) -> int | None:
        if not len(self.steps):
            return None
        return int(self.steps[np.argmin(np.abs(self.steps - step))])

    def latest_evaluation(self, step: int) -> dict[str, Any] | None:
        index = int(np.searchsorted(self.eval_steps, step, side="right")) - 1
        return self.eval_records[index] if index >= 0 else None

    def checkpoint_for(self, step: int) -> int | None:
        """The policy the dashboard shows for `step`: the latest checkpoint at or before it, a
        policy that existed then; None before the first (a later policy would show what
        training had not yet reached)."""
        earlier = [s for s in self.checkpoint_steps if s <= step]
        return max(earlier) if earlier else None

    def stage_at(self, step: int) -> Stage | None:
        return next((s for s in self.stages if s.start_step <= step <= s.end_step), None)

    def reward_component_names(self) -> list[str]:
        names: dict[str, None] = {}
        for record in self.eval_records:
            names.update(dict.fromkeys(record.get("reward_components") or {}))
        return list(names)


def served_stages(run: Run, intervals: int) -> tuple[list[Stage], str | None]:
    """The stages `explain.detect_stages` finds; none, and why, where it cannot (no interval
    yet, or the detector failed)."""
    if intervals == 0:
        return [], "no causal intervals yet"
    try:
        stages = detect_stages(run)
    except Exception as error:  # a detector failure costs the bands, not the whole timeline
        log.exception("stage detection failed for %s", run.path)
        return [], f"stage detection failed: {error}"
    return stages, None if stages else "the detector found no stages"
