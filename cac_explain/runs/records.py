"""Record streams: JSON Lines encoding, validation, and an incremental reader of a growing file."""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from numbers import Integral, Real
from pathlib import Path
from typing import Any

import numpy as np

from cac_explain.runs.errors import CorruptRunError, InvalidRecordError


@dataclass(frozen=True)
class CorruptLine:
    """A complete line of a stream that a lenient reader skipped."""

    file: Path
    line: int
    reason: str

    def __str__(self) -> str:
        return f"{self.file}:{self.line}: {self.reason}"


# Train-record fields with one value per action dimension: the policy's entropy of each dimension
# (-E[log pi(a_i|s)], tanh correction included) and its mean log std, on the actor's batch.
TRAIN_ACTION_FIELDS = ("entropy_per_dim", "log_std_per_dim")


def to_json_value(value: Any) -> Any:
    """Plain JSON types from what a trainer naturally holds (numpy scalars and arrays, tuples).

    Non-finite floats become ``null``: standard JSON (and the browser's ``JSON.parse``) has no NaN.
    """
    if isinstance(value, Mapping):
        return {str(key): to_json_value(item) for key, item in value.items()}
    if isinstance(value, np.ndarray):
        return to_json_value(value.tolist())
    if isinstance(value, (list, tuple)):
        return [to_json_value(item) for item in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, Integral):
        return int(value)
    if isinstance(value, Real):
        number = float(value)
        return number if math.isfinite(number) else None
    if value is None or isinstance(value, str):
        return value
    raise InvalidRecordError(f"{type(value).__name__} value {value!r} cannot be stored as JSON")


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _check_dimension_list(
    record: Mapping[str, Any], key: str, names: Sequence[str], *, required: bool
) -> None:
    if not required and record.get(key) is None:
        return
    values = record.get(key)
    if not isinstance(values, list):
        raise InvalidRecordError(f"{key!r} must be a list, got {type(values).__name__}")
    if len(values) != len(names):
        raise InvalidRecordError(
            f"{key!r} has {len(values)} entries for {len(names)} dimensions {list(names)}"
        )
    if required and not all(_is_number(v) and math.isfinite(v) for v in values):
        raise InvalidRecordError(f"{key!r} must hold finite numbers, got {values}")
    if not all(v is None or _is_number(v) for v in values):
        raise InvalidRecordError(f"{key!r} must hold numbers or null, got {values}")


def validate_record(
    stream: str,
    record: Mapping[str, Any],
    action_names: Sequence[str],
    observation_names: Sequence[str],
) -> None:
    """Raise InvalidRecordError unless ``record`` (already plain JSON) fits ``stream``."""
    if not isinstance(record, Mapping):
        raise InvalidRecordError(f"a record is a JSON object, got {type(record).__name__}")
    step = record.get("step")
    if not isinstance(step, int) or isinstance(step, bool) or step < 0:
        raise InvalidRecordError(f"'step' must be a non-negative int, got {step!r}")
    if stream == "timeline":
        _check_dimension_list(record, "weights", action_names, required=True)
        _check_dimension_list(record, "action_coefficients", action_names, required=False)
        _check_dimension_list(record, "observation_coefficients", observation_names, required=False)
        for bound in ("lo", "hi"):
            _check_dimension_list(record, f"weights_{bound}", action_names, required=False)
            _check_dimension_list(
                record, f"action_coefficients_{bound}", action_names, required=False
            )
            _check_dimension_list(
                record, f"observation_coefficients_{bound}", observation_names, required=False
            )
    elif stream == "train":
        for key in TRAIN_ACTION_FIELDS:
            _check_dimension_list(record, key, action_names, required=False)


def encode_line(record: Mapping[str, Any]) -> bytes:
    return (json.dumps(record, ensure_ascii=False, allow_nan=False) + "\n").encode("utf-8")


@dataclass
class StreamTail:
    """Reads a stream file from where it last stopped, keeping only complete lines.

    A line without its newline is an append in flight (or a crash's leftover) and is left for the
    next read. If the file shrank or was replaced (a resume truncates streams by rename), it is
    read again from the start.
    """

    stream: str
    path: Path
    action_names: Sequence[str]
    observation_names: Sequence[str]
    strict: bool = False
    records: list[dict[str, Any]] = field(default_factory=list)
    corrupt_lines: list[CorruptLine] = field(default_factory=list)
    _offset: int = field(default=0, init=False)
    _lines_read: int = field(default=0, init=False)
    _file_id: tuple[int, int] | None = field(default=None, init=False)

    @property
    def last_step(self) -> int | None:
        return self.records[-1]["step"] if self.records else None

    def _reset(self) -> None:
        self.records = []
        self.corrupt_lines = []
        self._offset = 0
        self._lines_read = 0

    def read_new(self) -> bool:
        """Take in the complete lines appended since the last call; True if anything changed."""
        try:
            handle = open(self.path, "rb")
        except FileNotFoundError:
            changed = bool(self.records or self.corrupt_lines)
            self._reset()
            self._file_id = None
            return changed
        with handle:
            stat = os.fstat(handle.fileno())
            file_id = (stat.st_dev, stat.st_ino)
            changed = False
            if file_id != self._file_id or stat.st_size < self._offset:
                changed = bool(self.records or self.corrupt_lines)
                self._reset()
                self._file_id = file_id
            handle.seek(self._offset)
            data = handle.read()
        complete_end = data.rfind(b"\n") + 1
        if complete_end == 0:
            return changed
        # Parsed into locals first: a strict reader that raises keeps its state, and can retry.
        records: list[dict[str, Any]] = []
        corrupt_lines: list[CorruptLine] = []
        line_number = self._lines_read
        for raw in data[:complete_end].split(b"\n")[:-1]:
            line_number += 1
            previous_step = records[-1]["step"] if records else self.last_step
            try:
                records.append(self._parse(raw, previous_step))
            except (ValueError, InvalidRecordError) as error:
                reason = f"unreadable record ({error})"
                if self.strict:
                    raise CorruptRunError(self.path, line_number, reason) from error
                corrupt_lines.append(CorruptLine(self.path, line_number, reason))
        self.records += records
        self.corrupt_lines += corrupt_lines
        self._lines_read = line_number
        self._offset += complete_end
        return True

    def _parse(self, raw: bytes, previous_step: int | None) -> dict[str, Any]:
        record = json.loads(raw)
        validate_record(self.stream, record, self.action_names, self.observation_names)
        if previous_step is not None and record["step"] <= previous_step:
            raise InvalidRecordError(
                f"step {record['step']} does not increase on the previous step {previous_step}"
            )
        return record
