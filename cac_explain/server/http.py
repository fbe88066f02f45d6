"""What every router shares about HTTP: the error tables of its routes, download names, the
checkpoint a URL names, and the rendering package's and the exporters' errors as statuses (media
types are the export table's, `export.formats`)."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from urllib.parse import quote

from fastapi import HTTPException

from cac_explain.server.models import ErrorMessage
from cac_explain.server.registry import ServedRun

NOT_FOUND = {404: {"model": ErrorMessage}}
NOT_FOUND_OR_CONFLICT = {404: {"model": ErrorMessage}, 409: {"model": ErrorMessage}}


def attachment(filename: str) -> str:
    """Content-Disposition for any run name: an ASCII fallback plus the exact UTF-8 name."""
    fallback = filename.encode("ascii", "replace").decode().replace('"', "_")
    return f"attachment; filename=\"{fallback}\"; filename*=UTF-8''{quote(filename)}"


def checkpoint_step(entry: ServedRun, step: int) -> int:
    """`step` if the run has a policy checkpoint there; a 404 listing some that exist if not."""
    steps = entry.snapshot.checkpoint_steps
    if step not in steps:
        hint = f"checkpoints: {', '.join(map(str, steps[:12]))}" if steps else "none yet"
        raise HTTPException(404, f"run {entry.id!r} has no checkpoint at step {step}; {hint}")
    return step


def unknown_task(task_id: str) -> HTTPException:
    return HTTPException(
        409,
        f"this run was trained on task {task_id!r}, which this install does not have, so its "
        "scenes cannot be recorded or drawn (`cac-explain tasks` lists the tasks it has)",
    )


def require_known_task(entry: ServedRun) -> None:
    """Recording and rendering build the run's task: refuse at once, rather than queue a job
    that fails, when this install does not have it."""
    from cac_explain.envs import UnknownTaskError, task_spec

    try:
        task_spec(entry.run.task_id)
    except UnknownTaskError as error:
        raise unknown_task(error.task_id) from error


@contextmanager
def rendering_errors() -> Iterator[None]:
    """The rendering package's errors as the statuses its docs name (and 409, never 500, for a
    damaged rollout: rendering it again replaces it, or for a task this install lacks)."""
    from cac_explain.envs import UnknownTaskError
    from cac_explain.rendering import CorruptRolloutError, RenderingError
    from cac_explain.runs.errors import NoCheckpointError

    try:
        yield
    except NoCheckpointError as error:
        raise HTTPException(404, str(error)) from error
    except CorruptRolloutError as error:
        raise HTTPException(409, f"{error}; render it again to replace it") from error
    except RenderingError as error:
        raise HTTPException(404, str(error)) from error
    except UnknownTaskError as error:
        raise unknown_task(error.task_id) from error


@contextmanager
def export_errors() -> Iterator[None]:
    """What the exporters raise on purpose, as statuses: a 500 would be a bug of ours."""
    try:
        yield
    except ImportError as error:
        raise HTTPException(409, f"this export is not available on this server: {error}") from error
    except LookupError as error:
        raise HTTPException(404, str(error)) from error
    except ValueError as error:
        raise HTTPException(422, str(error)) from error
