"""A run as a TensorBoard log: every train, timeline and eval record as scalars, under the tags of
`runs.tensorboard` (those the trainer's `--tensorboard` hook writes while it trains), and the
checkpoints' post hoc reward-term fits under `posthoc/`."""

from __future__ import annotations

import os
from datetime import datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cac_explain.export.output import as_run
from cac_explain.runs.posthoc import term_fit_records
from cac_explain.runs.tensorboard import STREAMS, EventWriter, posthoc_scalars, record_scalars

if TYPE_CHECKING:
    from cac_explain.export.formats import ExportOptions
    from cac_explain.runs import Run


def _wall_clock(run: Run):
    """step -> the wall time (seconds since the epoch) at which training reached it: the run's
    start plus the train records' `wall_seconds`, interpolated between them; the start where the
    run recorded neither."""
    start = 0.0
    if run.created:
        try:
            start = datetime.fromisoformat(run.created).timestamp()
        except ValueError:
            start = 0.0
    timed = [
        (record["step"], record["wall_seconds"])
        for record in run.records("train")
        if isinstance(record.get("wall_seconds"), (int, float))
    ]
    if not timed:
        return lambda step: start
    steps, seconds = (np.asarray(column, dtype=float) for column in zip(*timed, strict=True))
    return lambda step: start + float(np.interp(step, steps, seconds))


def export_tensorboard(
    run: Run | str | os.PathLike[str], out: str | os.PathLike[str] | None
) -> Path:
    """Write `run`'s records and its post hoc term fits as one event file into the folder `out`
    (made if missing; files already there are kept, so several runs can share a parent folder as
    TensorBoard expects, one subfolder each). Events go in step order; returns `out`."""
    if out is None:
        raise ValueError("a TensorBoard export is a folder of event files: name it with --out")
    run = as_run(run)
    wall = _wall_clock(run)
    names = run.action_names
    events = [
        (record["step"], order, record_scalars(stream, record, names))
        for order, stream in enumerate(STREAMS)
        for record in run.records(stream)
    ]
    events += [
        (stored["step"], len(STREAMS), posthoc_scalars(stored["fit"], names))
        for stored in term_fit_records(run.path)
    ]
    with EventWriter(out) as writer:
        writer.start(0, wall(0))
        # A post hoc fit is written at its checkpoint's step and that step's training time: the
        # step axis it belongs on, though it was computed later.
        for step, _, scalars in sorted(events, key=lambda event: event[:2]):
            writer.scalars(step, scalars, wall(step))
    return Path(out)


def write_tensorboard(run: Run, what: str, fmt: str, out: Any, options: ExportOptions) -> Any:
    """`formats.EXPORTS`' writer of every record as TensorBoard scalars in the folder ``out``."""
    return export_tensorboard(run, out)
