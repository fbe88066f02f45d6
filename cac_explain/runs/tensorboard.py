"""A run's records as TensorBoard scalars, the ecosystem's dashboard.

One mapping from records to tags serves both writers, so they give the same events: the
trainer's `--tensorboard` hook (`training.hooks.TensorBoardHook`, as training goes) and
`cac-explain export RUN --format tensorboard` (`export.tensorboard`, for any existing run).

Tags, with `<a>` an action dimension's name and `<c>` a reward component's:

* `train/<field>` for every number of a train record (losses, temperature, entropy, speed...),
  `train/<field>/<a>` for its per-dimension lists (`entropy_per_dim`, `log_std_per_dim`);
* `causal_weight/<a>` with `causal_weight_lo/<a>` and `causal_weight_hi/<a>` (the bootstrap
  interval, where recorded), `causal_coefficient/<a>` (the reward row) and its interval, and
  `causal/<field>` for the causal step's numbers (`applied` as 1 or 0, `n_samples`, `seconds`);
* `eval/<field>` (`mean_return`, `success_rate`, ...) and `eval/reward_components/<c>`;
* `terms/<t>/weight/<a>`, `terms/<t>/coefficient/<a>` (each with `_lo` and `_hi`) and
  `terms/<t>/<field>` (`variance_share` and its interval, `n_failed_resamples`) for each reward
  term `<t>` a causal step fitted (its record's `terms`);
* `posthoc/<tag>`: a checkpoint's post hoc term fit (`cac-explain term-weights`), at the
  checkpoint's step, under the tags of a timeline record (`posthoc/causal_weight/<a>`,
  `posthoc/terms/<t>/weight/<a>`, ...); the export writes them, training has none.

Values are written as TensorBoard's float32 `simple_value`; a missing or non-finite number is
left out, never written as 0.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

STREAMS = ("train", "timeline", "eval")
# Per-dimension lists of a timeline record and the tag each is written under.
_TIMELINE_VECTORS = {
    "weights": "causal_weight",
    "weights_lo": "causal_weight_lo",
    "weights_hi": "causal_weight_hi",
    "action_coefficients": "causal_coefficient",
    "action_coefficients_lo": "causal_coefficient_lo",
    "action_coefficients_hi": "causal_coefficient_hi",
}
_STREAM_PREFIX = {"train": "train", "timeline": "causal", "eval": "eval"}
# Per-dimension lists of a reward term's fit and the tag part each is written under.
_TERM_VECTORS = {
    "weights": "weight",
    "weights_lo": "weight_lo",
    "weights_hi": "weight_hi",
    "action_coefficients": "coefficient",
    "action_coefficients_lo": "coefficient_lo",
    "action_coefficients_hi": "coefficient_hi",
}
POSTHOC_PREFIX = "posthoc"


def _number(value: Any) -> float | None:
    if isinstance(value, bool):
        return float(value)
    if isinstance(value, (int, float)) and math.isfinite(value):
        return float(value)
    return None


def record_scalars(
    stream: str, record: dict[str, Any], action_names: Sequence[str]
) -> list[tuple[str, float]]:
    """(tag, value) of every finite number in one record of `stream` (train, timeline, eval)."""
    if stream not in STREAMS:
        raise ValueError(f"stream must be one of {STREAMS}, got {stream!r}")
    prefix = _STREAM_PREFIX[stream]
    scalars: list[tuple[str, float]] = []
    for key, value in record.items():
        if key == "step":
            continue
        if isinstance(value, list) and len(value) == len(action_names):
            base = _TIMELINE_VECTORS.get(key) if stream == "timeline" else f"{prefix}/{key}"
            if base is None:
                continue
            for name, item in zip(action_names, value, strict=True):
                if (number := _number(item)) is not None:
                    scalars.append((f"{base}/{name}", number))
        elif isinstance(value, dict) and stream == "eval":
            for name, item in value.items():
                if (number := _number(item)) is not None:
                    scalars.append((f"eval/{key}/{name}", number))
        elif isinstance(value, dict) and stream == "timeline" and key == "terms":
            scalars.extend(_term_scalars(value, action_names))
        elif (number := _number(value)) is not None:
            scalars.append((f"{prefix}/{key}", number))
    return scalars


def _term_scalars(terms: dict[str, Any], action_names: Sequence[str]) -> list[tuple[str, float]]:
    scalars: list[tuple[str, float]] = []
    for term, fit in terms.items():
        for key, value in fit.items():
            if isinstance(value, list):
                part = _TERM_VECTORS.get(key)
                if part is None or len(value) != len(action_names):
                    continue
                for name, item in zip(action_names, value, strict=True):
                    if (number := _number(item)) is not None:
                        scalars.append((f"terms/{term}/{part}/{name}", number))
            elif (number := _number(value)) is not None:
                scalars.append((f"terms/{term}/{key}", number))
    return scalars


def posthoc_scalars(fit: dict[str, Any], action_names: Sequence[str]) -> list[tuple[str, float]]:
    """(tag, value) of a checkpoint's post hoc term fit (the `fit` of its stored record, a
    timeline record's fields): the timeline's tags under `posthoc/`, so TensorBoard shows them
    beside, never in, the training's."""
    return [
        (f"{POSTHOC_PREFIX}/{tag}", value)
        for tag, value in record_scalars("timeline", fit, action_names)
    ]


class EventWriter:
    """One TensorBoard event file in `logdir` (made if missing; other files there are kept, as
    TensorBoard reads every event file of a folder)."""

    def __init__(self, logdir: str | os.PathLike[str]) -> None:
        from cac_explain.extras import require

        require("tensorboard", "TensorBoard event files")
        from tensorboard.summary.writer.event_file_writer import EventFileWriter

        self.logdir = Path(logdir)
        self.logdir.mkdir(parents=True, exist_ok=True)
        self._writer = EventFileWriter(str(self.logdir))

    def start(self, step: int, wall_time: float | None = None) -> None:
        """A session whose first event is at `step`: TensorBoard drops the events a previous
        session wrote at `step` or later (a run resumed from an earlier resume state rewrites
        them)."""
        from tensorboard.compat.proto.event_pb2 import Event, SessionLog

        self._writer.add_event(
            Event(
                step=step,
                wall_time=time.time() if wall_time is None else wall_time,
                session_log=SessionLog(status=SessionLog.START),
            )
        )

    def scalars(
        self, step: int, scalars: Sequence[tuple[str, float]], wall_time: float | None = None
    ) -> None:
        from tensorboard.compat.proto.event_pb2 import Event
        from tensorboard.compat.proto.summary_pb2 import Summary

        if not scalars:
            return
        values = [Summary.Value(tag=tag, simple_value=value) for tag, value in scalars]
        self._writer.add_event(
            Event(
                step=step,
                wall_time=time.time() if wall_time is None else wall_time,
                summary=Summary(value=values),
            )
        )

    def flush(self) -> None:
        self._writer.flush()

    def close(self) -> None:
        self._writer.close()

    def __enter__(self) -> EventWriter:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()
