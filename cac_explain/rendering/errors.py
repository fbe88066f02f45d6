"""Errors of the rendering package; each says which HTTP status a server should answer with."""

from __future__ import annotations

from pathlib import Path


class RenderingError(Exception):
    """Base class of everything `cac_explain.rendering` raises on purpose."""


class CorruptRolloutError(RenderingError, ValueError):
    """A rollout's files are truncated, garbled or inconsistent (a server answers 500 with the
    reason, or re-records the rollout)."""

    def __init__(self, path: Path, reason: str) -> None:
        self.path = path
        self.reason = reason
        super().__init__(f"{path}: {reason}")


class NotRenderedError(RenderingError, LookupError):
    """The frames asked for are not in the cache yet (a server answers 404 and submits a job)."""


class FrameIndexError(RenderingError, IndexError):
    """A frame index outside the rollout (a server answers 404)."""


class UnknownJobError(RenderingError, KeyError):
    """`RenderWorker.job_status` of an id it never handed out (a server answers 404)."""

    def __str__(self) -> str:
        return str(self.args[0])


class UnsafePathError(RenderingError, ValueError):
    """A cache path would resolve outside its run directory (a symlink pointing away)."""
