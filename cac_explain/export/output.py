"""Where an export goes: bytes back to the caller (the dashboard's download buttons), or a file."""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cac_explain.runs.atomic import write_bytes

if TYPE_CHECKING:
    from cac_explain.runs import Run


def as_run(run: Run | str | os.PathLike[str]) -> Run:
    """A Run as it is, or the run in a directory."""
    from cac_explain.runs import Run, open_run

    return run if isinstance(run, Run) else open_run(run)


def deliver(data: bytes, out: str | os.PathLike[str] | None) -> bytes | Path:
    """``data`` itself when ``out`` is None; otherwise ``data`` written to ``out`` (its folder
    made if needed) through a temp file and a rename, so a reader never sees half an export."""
    if out is None:
        return data
    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_bytes(path, data)
    return path


def run_summary(run: Run) -> dict[str, Any]:
    """What every exported file says about its run: its folder's name, never a path of the
    machine that exported it (an export is shared)."""
    return {
        "run": Path(run.path).name,
        "task_id": run.task_id,
        "algo": run.algo,
        "seed": run.seed,
        "action_names": run.action_names,
        "observation_names": run.observation_names,
    }


def check_format(fmt: str, allowed: tuple[str, ...], what: str) -> str:
    fmt = fmt.lower().lstrip(".")
    if fmt not in allowed:
        raise ValueError(f"{what} exports as {', '.join(allowed)}; not {fmt!r}")
    return fmt


def require_checkpoints(run: Run) -> None:
    """LookupError where a run has no policy checkpoint to roll out."""
    if not run.checkpoints:
        raise LookupError(f"{run.path} has no policy checkpoint to roll out")
