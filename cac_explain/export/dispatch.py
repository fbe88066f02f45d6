"""One entry point for the CLI and the dashboard: what to export, in which format."""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

from cac_explain.export.figures import FIGURE_FORMATS, export_figure
from cac_explain.export.filmstrip import FILMSTRIP_FORMATS, export_filmstrip
from cac_explain.export.output import as_run
from cac_explain.export.rerun_export import export_rollout_rrd, export_rrd
from cac_explain.export.tables import (
    STAGE_FORMATS,
    TABLE_FORMATS,
    export_metrics,
    export_stages,
    export_timeline,
)
from cac_explain.export.video import VIDEO_FORMATS, export_rollout

if TYPE_CHECKING:
    from cac_explain.runs import Run

ROLLOUT_FORMATS = (*VIDEO_FORMATS, "rrd")
# What each kind of export can be written as; the first format is the default.
FORMATS: dict[str, tuple[str, ...]] = {
    "timeline": (*TABLE_FORMATS, *FIGURE_FORMATS, "rrd", "ace-csv", "tensorboard"),
    "curves": (*TABLE_FORMATS, *FIGURE_FORMATS, "rrd", "tensorboard"),
    "stages": ("json", *(f for f in STAGE_FORMATS if f != "json"), *FILMSTRIP_FORMATS),
    "rollout": ROLLOUT_FORMATS,
}
# Formats written as a folder, not one file: no bytes to hand back, no download.
FOLDER_FORMATS = ("tensorboard",)
WHATS = tuple(FORMATS)
DEFAULT_FORMATS = {what: formats[0] for what, formats in FORMATS.items()}
_SUFFIXES = {"ace-csv": "causal_weight.csv"}


def default_out(
    run: Run, what: str, fmt: str, *, size: str = "single", step: int | None = None
) -> Path:
    """``<run name>-<what>[-<step>][-double].<fmt>`` in the working directory (a shipped run may
    be read-only): a rollout names its checkpoint, a double-column figure or video says so."""
    name = Path(run.path).name
    if fmt in FOLDER_FORMATS:
        return Path(f"{name}-{fmt}")
    if fmt in _SUFFIXES:
        return Path(f"{name}-{_SUFFIXES[fmt]}")
    parts = [name, what]
    if step is not None:
        parts.append(str(step))
    if size != "single" and (fmt in FIGURE_FORMATS or fmt in ROLLOUT_FORMATS or
                             fmt in FILMSTRIP_FORMATS):  # fmt: skip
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
    """Export ``what`` (timeline, curves, stages, rollout) of ``run`` as ``fmt`` (see
    ``FORMATS``): the bytes when ``out`` is None, else the path written. ``step`` picks the
    checkpoint of a rollout (the nearest; default the last). Stages as a figure or a video are
    the filmstrip (``export_filmstrip``), which renders one rollout per stage. ``tensorboard``
    (for timeline or curves alike) writes the whole run's records into the folder ``out``."""
    from cac_explain.export.ace import export_ace_csv

    if what not in FORMATS:
        raise ValueError(f"export one of {', '.join(WHATS)}; not {what!r}")
    fmt = (fmt or DEFAULT_FORMATS[what]).lower()
    if fmt not in FORMATS[what]:
        raise ValueError(f"{what} exports as {', '.join(FORMATS[what])}; not {fmt!r}")
    run = as_run(run)
    if fmt == "tensorboard":
        from cac_explain.export.tensorboard import export_tensorboard

        return export_tensorboard(run, out)
    if what == "rollout":
        if not run.checkpoints:
            raise LookupError(f"{run.path} has no policy checkpoint to roll out")
        if fmt == "rrd":
            return export_rollout_rrd(run, out, step=step, size=size)
        return export_rollout(run, fmt, out, step=step, size=size)
    if what == "stages" and fmt in FILMSTRIP_FORMATS:
        return export_filmstrip(run, fmt, out, size=size)
    if fmt in FIGURE_FORMATS:
        return export_figure(run, fmt, out, size, what=what)
    if fmt == "rrd":
        return export_rrd(run, out)
    if fmt == "ace-csv":
        return export_ace_csv(run, out)
    if what == "stages":
        return export_stages(run, fmt, out)
    if what == "curves":
        return export_metrics(run, fmt, out, layout=layout)
    return export_timeline(run, fmt, out, layout=layout)
