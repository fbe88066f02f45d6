"""Error types of the run store, so callers (trainer, server, CLI) can tell failures apart."""

from __future__ import annotations

from pathlib import Path


class RunStoreError(Exception):
    """Base class of every run-store error."""


class RunExistsError(RunStoreError):
    """A new run was asked for in a directory that already holds files."""


class RunLockedError(RunStoreError):
    """Another live process is writing this run."""


class IncompleteRunError(RunStoreError):
    """The directory is not a readable run: ``run.json`` is missing or unreadable."""


class StepOrderError(RunStoreError, ValueError):
    """A record's step does not increase on the previous one of its stream."""


class InvalidRecordError(RunStoreError, ValueError):
    """A record is not of the shape its stream requires."""


class CorruptRunError(RunStoreError):
    """A complete line in the middle of a record stream cannot be read (strict reading only)."""

    def __init__(self, file: Path, line: int, reason: str) -> None:
        super().__init__(f"{file}:{line}: {reason}")
        self.file = file
        self.line = line
        self.reason = reason


class CorruptCheckpointError(RunStoreError):
    """A checkpoint or resume-state file is truncated, empty, or not safetensors."""

    def __init__(self, file: Path, reason: str) -> None:
        super().__init__(f"{file}: {reason}")
        self.file = file
        self.reason = reason


class NoCheckpointError(RunStoreError, KeyError):
    """The run has no policy checkpoint at the step asked for (a server answers 404)."""

    def __init__(self, run_path: Path, step: object, available: list[int]) -> None:
        self.run_path = run_path
        self.step = step
        self.available = available
        if available:
            shown = ", ".join(str(s) for s in available[:8])
            shown += ", ..." if len(available) > 8 else ""
            message = f"{run_path} has no checkpoint at step {step!r}; checkpoints: {shown}"
        else:
            message = f"{run_path} has no policy checkpoint yet"
        super().__init__(message)

    def __str__(self) -> str:
        # KeyError's own __str__ would print the message in quotes.
        return str(self.args[0])
