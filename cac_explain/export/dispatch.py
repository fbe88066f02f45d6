"""One entry point for the CLI and the dashboard: what to export, in which format (the rows of
`formats.EXPORTS`)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

from cac_explain.export.formats import (
    DEFAULT_FORMATS,
    FIGURE_FORMATS,
    FILE_FORMATS,
    FORMATS,
    VIDEO_FORMATS,
    WHATS,
    ExportOptions,
    export_row,
)
from cac_explain.export.output import as_run

if TYPE_CHECKING:
    from cac_explain.runs import Run

__all__ = ["DEFAULT_FORMATS", "FORMATS", "WHATS", "default_out", "export"]

# Formats whose file name says which width they were drawn or rendered at.
_SIZED = (*FIGURE_FORMATS, *VIDEO_FORMATS, "rrd")


def default_out(
    run: Run, what: str, fmt: str, *, size: str = "single", step: int | None = None
) -> Path:
    """``<run name>-<what>[-<step>][-double].<fmt>`` in the working directory (a shipped run may
    be read-only): a rollout names its checkpoint, a double-column figure or video says so."""
    name = Path(run.path).name
    file_format = FILE_FORMATS[fmt]
    if file_format.folder:
        return Path(f"{name}-{fmt}")
    if file_format.file_name is not None:
        return Path(f"{name}-{file_format.file_name}")
    parts = [name, what]
    if step is not None:
        parts.append(str(step))
    if size != "single" and fmt in _SIZED:
        parts.append(size)
    return Path(f"{'-'.join(parts)}.{fmt}")


def export(
    run: Run | str | os.PathLike[str],
    what: str = "timeline",
    fmt: str | None = None,
    out: str | os.PathLike[str] | None = None,
    *,
    size: str = "single",
    layout: str = "long",
    step: int | None = None,
) -> bytes | Path:
    """Export ``what`` (timeline, curves, stages, terms, rollout, group) of ``run`` as ``fmt`` (see
    ``FORMATS``): the bytes when ``out`` is None, else the path written. ``step`` picks the
    checkpoint of a rollout (the nearest; default the last). Stages as a figure or a video are
    the filmstrip (``export_filmstrip``), which renders one rollout per stage. ``tensorboard``
    (for timeline or curves alike) writes the whole run's records into the folder ``out``; a
    group is the runs of ``run``'s task and variant in its folder."""
    row = export_row(what, (fmt or DEFAULT_FORMATS.get(what, "")).lower())
    return row.write(as_run(run), out, ExportOptions(size=size, layout=layout, step=step))
