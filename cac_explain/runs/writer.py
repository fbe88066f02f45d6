"""RunWriter: the trainer's side of the run store."""

from __future__ import annotations

import fcntl
import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

import torch

from cac_explain.runs.atomic import fsync_path, is_temp_entry, write_bytes
from cac_explain.runs.checkpoints import load_tensors, save_tensors
from cac_explain.runs.errors import (
    CorruptCheckpointError,
    RunExistsError,
    RunLockedError,
    StepOrderError,
)
from cac_explain.runs.layout import (
    CHECKPOINT_DIR,
    FORMAT_VERSION,
    LOCK_FILE,
    RESUME_DIR,
    RUN_FILE,
    STREAMS,
    policy_checkpoints,
    policy_path,
    resume_markers,
    resume_paths,
    stream_path,
)
from cac_explain.runs.records import (
    CorruptLine,
    StreamTail,
    encode_line,
    to_json_value,
    validate_record,
)
from cac_explain.runs.run_info import (
    RunInfoFields,
    build_run_info,
    encode_run_info,
    read_run_info,
)

# Keys the writer puts in every policy checkpoint's header; a caller may not contradict them.
_POLICY_HEADER_KEYS = frozenset(
    {"format", "format_version", "step", "algo", "task_id", "dtype", "action_names",
     "observation_names", "action_dim", "observation_dim"}
)  # fmt: skip


@dataclass(frozen=True)
class ResumeState:
    """What ``save_resume_state`` stored, handed back by ``RunWriter.resume``."""

    step: int
    tensors: dict[str, torch.Tensor]
    extra: dict[str, Any]


def _lock(run_dir: Path) -> int:
    fd = os.open(run_dir / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise RunLockedError(f"{run_dir} is being written by another process") from None
    return fd


def _check_keep_resume_states(keep_resume_states: int) -> None:
    if keep_resume_states < 1:
        raise ValueError(f"keep_resume_states must be at least 1, got {keep_resume_states}")


def _float_dtype_names(tensors: Mapping[str, torch.Tensor], dtype: torch.dtype | None) -> str:
    if dtype is not None:
        return str(dtype).removeprefix("torch.")
    names = {str(t.dtype).removeprefix("torch.") for t in tensors.values() if t.is_floating_point()}
    return ",".join(sorted(names))


class RunWriter(RunInfoFields):
    """Appends records and saves checkpoints of one run; one writer per run (a file lock)."""

    def __init__(
        self,
        run_dir: Path,
        run_info: dict[str, Any],
        lock_fd: int,
        *,
        keep_resume_states: int,
        sync_every_append: bool,
        resume_step: int | None = None,
        warnings: Sequence[CorruptLine] = (),
    ) -> None:
        """Use ``RunWriter.create`` or ``RunWriter.resume``; this takes an already locked run."""
        self.path = run_dir
        self.run_info = run_info
        self.keep_resume_states = keep_resume_states
        self.sync_every_append = sync_every_append
        self.warnings = list(warnings)
        self._lock_fd: int | None = lock_fd
        self._resume_step = resume_step
        self._last_steps: dict[str, int | None] = {}
        self._stream_fds: dict[str, int] = {}
        for stream in STREAMS:
            path = stream_path(run_dir, stream)
            tail = StreamTail(stream, path, self.action_names, self.observation_names)
            tail.read_new()
            self._last_steps[stream] = tail.last_step
            self._stream_fds[stream] = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        (run_dir / CHECKPOINT_DIR).mkdir(exist_ok=True)
        (run_dir / RESUME_DIR).mkdir(exist_ok=True)
        fsync_path(run_dir)

    @classmethod
    def create(
        cls,
        path: str | os.PathLike[str],
        *,
        task_id: str,
        algo: str,
        config: Mapping[str, Any],
        seed: int,
        action_names: Sequence[str],
        observation_names: Sequence[str],
        reward_terms: Mapping[str, Any] | None = None,
        keep_resume_states: int = 1,
        sync_every_append: bool = False,
    ) -> RunWriter:
        """Start a new run in ``path``, which must not exist or be an empty directory.
        `reward_terms`: the task's declared terms (`envs.RewardTerms.to_record()`), if any."""
        _check_keep_resume_states(keep_resume_states)
        run_dir = Path(path)
        if run_dir.exists() and (not run_dir.is_dir() or any(run_dir.iterdir())):
            raise RunExistsError(f"{run_dir} is not empty; resume it, or choose a new directory")
        run_info = build_run_info(
            task_id=task_id,
            algo=algo,
            config=config,
            seed=seed,
            action_names=action_names,
            observation_names=observation_names,
            reward_terms=reward_terms,
        )
        run_dir.mkdir(parents=True, exist_ok=True)
        lock_fd = _lock(run_dir)
        try:
            write_bytes(run_dir / RUN_FILE, encode_run_info(run_info))
            return cls(
                run_dir,
                run_info,
                lock_fd,
                keep_resume_states=keep_resume_states,
                sync_every_append=sync_every_append,
            )
        except BaseException:
            os.close(lock_fd)
            raise

    @classmethod
    def resume(
        cls,
        path: str | os.PathLike[str],
        *,
        keep_resume_states: int = 1,
        sync_every_append: bool = False,
    ) -> tuple[RunWriter, ResumeState | None]:
        """Reopen a run at its newest complete resume state and drop everything after it.

        Every stream keeps only its records with ``step <= state.step``; policy checkpoints and
        resume states after it are deleted. With no resume state at all, the run is emptied back to
        its ``run.json`` and ``None`` is returned: the trainer starts again at step 0.
        """
        _check_keep_resume_states(keep_resume_states)
        run_dir = Path(path)
        run_info = read_run_info(run_dir)
        lock_fd = _lock(run_dir)
        try:
            state = _newest_resume_state(run_dir)
            step = state.step if state is not None else -1
            _delete_after(run_dir, step)
            warnings = _truncate_streams(run_dir, run_info, step)
            writer = cls(
                run_dir,
                run_info,
                lock_fd,
                keep_resume_states=keep_resume_states,
                sync_every_append=sync_every_append,
                resume_step=state.step if state is not None else None,
                warnings=warnings,
            )
        except BaseException:
            os.close(lock_fd)
            raise
        return writer, state

    def last_step(self, stream: str) -> int | None:
        """The step of the newest record of ``stream`` ("timeline", "eval" or "train")."""
        stream_path(self.path, stream)  # rejects an unknown stream name
        return self._last_steps[stream]

    def append_timeline(self, record: Mapping[str, Any]) -> None:
        """One causal interval: ``step`` and ``weights`` (one finite float per action) at least."""
        self._append("timeline", record)

    def append_eval(self, record: Mapping[str, Any]) -> None:
        self._append("eval", record)

    def append_train(self, record: Mapping[str, Any]) -> None:
        self._append("train", record)

    def _append(self, stream: str, record: Mapping[str, Any]) -> None:
        fd = self._open_fd(stream)
        plain = to_json_value(record)
        validate_record(stream, plain, self.action_names, self.observation_names)
        step = plain["step"]
        last = self._last_steps[stream]
        if last is not None and step <= last:
            raise StepOrderError(f"{stream} step {step} does not increase on step {last}")
        if self._resume_step is not None and step <= self._resume_step:
            raise StepOrderError(
                f"{stream} step {step} is not after the resume state at step {self._resume_step}; "
                "append a step's records before saving its resume state"
            )
        line = encode_line(plain)
        end_before = os.fstat(fd).st_size
        try:
            # One write of the whole line: concurrent readers see either none of it or a prefix
            # without the newline, which they leave for their next read.
            written = os.write(fd, line)
            while written < len(line):
                written += os.write(fd, line[written:])
        except BaseException:
            # A half-written line would glue onto the next append and corrupt both.
            os.ftruncate(fd, end_before)
            raise
        if self.sync_every_append:
            os.fdatasync(fd)
        self._last_steps[stream] = step

    def save_policy(
        self,
        step: int,
        tensors: Mapping[str, torch.Tensor],
        metadata: Mapping[str, Any] | None = None,
        dtype: torch.dtype | None = None,
    ) -> Path:
        """Write ``checkpoints/policy-<step>.safetensors``; ``dtype`` casts floating tensors.

        ``metadata`` (network config, anything JSON) joins the header beside the keys the writer
        sets itself: step, algo, task id, dtype, and the dimension names and sizes.
        """
        self._check_open()
        existing = policy_checkpoints(self.path)
        if existing and step <= existing[-1][0]:
            raise StepOrderError(f"policy step {step} is not after the newest, {existing[-1][0]}")
        header = {
            "format": "cac-explain/policy",
            "format_version": FORMAT_VERSION,
            "step": step,
            "algo": self.algo,
            "task_id": self.task_id,
            "dtype": _float_dtype_names(tensors, dtype),
            "action_names": self.action_names,
            "observation_names": self.observation_names,
            "action_dim": len(self.action_names),
            "observation_dim": len(self.observation_names),
        }
        for key, value in (metadata or {}).items():
            if key in _POLICY_HEADER_KEYS and to_json_value(value) != header[key]:
                raise ValueError(f"metadata {key}={value!r} contradicts {header[key]!r}")
            header[key] = to_json_value(value)
        self.sync()
        path = policy_path(self.path, step)
        save_tensors(path, tensors, header, dtype=dtype)
        return path

    def save_resume_state(
        self,
        step: int,
        tensors: Mapping[str, torch.Tensor],
        extra: Mapping[str, Any] | None = None,
    ) -> None:
        """Save everything needed to continue after ``step``; keeps the newest K states.

        Call it after the step's records are appended: a resumed run keeps records up to ``step``.
        ``extra`` holds the non-tensor state (counters, numpy RNG state) as JSON.
        """
        self._check_open()
        if self._resume_step is not None and step <= self._resume_step:
            raise StepOrderError(f"resume step {step} is not after the last, {self._resume_step}")
        # Streams reach the disk first, so a durable state never points past durable records.
        self.sync()
        tensors_path, marker_path = resume_paths(self.path, step)
        save_tensors(tensors_path, tensors, {"format": "cac-explain/resume", "step": step})
        marker = {
            "format_version": FORMAT_VERSION,
            "step": step,
            "tensors_file": tensors_path.name,
            "tensors_bytes": tensors_path.stat().st_size,
            "extra": to_json_value(dict(extra or {})),
        }
        write_bytes(marker_path, json.dumps(marker, allow_nan=False).encode())
        self._resume_step = step
        for old_step, old_marker in resume_markers(self.path)[: -self.keep_resume_states]:
            # The marker goes first: a state without its marker is never taken as complete.
            old_marker.unlink()
            resume_paths(self.path, old_step)[0].unlink(missing_ok=True)
        fsync_path(self.path / RESUME_DIR)

    def sync(self) -> None:
        """fsync every stream (done by the checkpoint saves and by ``close``)."""
        for fd in self._stream_fds.values():
            os.fsync(fd)

    def close(self) -> None:
        """Sync and close the streams and release the run's lock; closing twice is harmless."""
        if self._lock_fd is None:
            return
        self.sync()
        for fd in self._stream_fds.values():
            os.close(fd)
        self._stream_fds.clear()
        os.close(self._lock_fd)
        self._lock_fd = None

    def _check_open(self) -> None:
        if self._lock_fd is None:
            raise ValueError(f"the writer of {self.path} is closed")

    def _open_fd(self, stream: str) -> int:
        self._check_open()
        return self._stream_fds[stream]

    def __enter__(self) -> RunWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()


def _read_marker(marker_path: Path, step: int) -> dict[str, Any]:
    tensors_path = resume_paths(marker_path.parent.parent, step)[0]
    try:
        marker = json.loads(marker_path.read_bytes())
    except ValueError as error:
        raise CorruptCheckpointError(marker_path, f"not valid JSON: {error}") from error
    if not isinstance(marker, dict) or marker.get("step") != step:
        raise CorruptCheckpointError(marker_path, f"does not describe step {step}")
    if not tensors_path.exists() or tensors_path.stat().st_size != marker.get("tensors_bytes"):
        raise CorruptCheckpointError(tensors_path, "missing, or not the size its marker records")
    return marker


def _newest_resume_state(run_dir: Path) -> ResumeState | None:
    """The newest resume state that loads completely; older ones stand in for a damaged newest."""
    markers = resume_markers(run_dir)
    first_error: CorruptCheckpointError | None = None
    for step, marker_path in reversed(markers):
        try:
            marker = _read_marker(marker_path, step)
            tensors, _ = load_tensors(resume_paths(run_dir, step)[0])
        except CorruptCheckpointError as error:
            first_error = first_error or error
            continue
        return ResumeState(step=step, tensors=tensors, extra=marker["extra"])
    if first_error is not None:
        # Starting over would silently throw the training away; let a person decide.
        raise first_error
    return None


def _delete_after(run_dir: Path, step: int) -> None:
    """Remove policies and resume files after ``step``, and temp files a crash left behind."""
    doomed = [path for policy_step, path in policy_checkpoints(run_dir) if policy_step > step]
    for folder in (run_dir, run_dir / CHECKPOINT_DIR, run_dir / RESUME_DIR):
        if folder.is_dir():
            doomed += [path for path in folder.iterdir() if is_temp_entry(path)]
    resume_dir = run_dir / RESUME_DIR
    if resume_dir.is_dir():
        kept = set()
        for kept_step, _ in resume_markers(run_dir):
            if kept_step <= step:
                kept.update(path.name for path in resume_paths(run_dir, kept_step))
        # Later states, and tensors whose marker was never written, would never be complete.
        doomed += [path for path in resume_dir.iterdir() if path.name not in kept]
    for path in doomed:
        path.unlink(missing_ok=True)
    for folder in (run_dir, run_dir / CHECKPOINT_DIR, resume_dir):
        if folder.is_dir():
            fsync_path(folder)


def _truncate_streams(run_dir: Path, run_info: Mapping[str, Any], step: int) -> list[CorruptLine]:
    """Rewrite each stream with only its valid records up to ``step`` (atomically, by rename)."""
    skipped: list[CorruptLine] = []
    for stream in STREAMS:
        path = stream_path(run_dir, stream)
        if not path.exists():
            continue
        tail = StreamTail(stream, path, run_info["action_names"], run_info["observation_names"])
        tail.read_new()
        skipped += tail.corrupt_lines
        kept = b"".join(encode_line(r) for r in tail.records if r["step"] <= step)
        if kept != path.read_bytes():
            write_bytes(path, kept)
    return skipped
