"""The ``ace-csv`` export: a run's weights in the official ACE code's own ``causal_weight.csv``
layout, for ACE's tools (the layout is read back by `importers/ace.py`, `import-ace`)."""

from __future__ import annotations

import csv
import io
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cac_explain.export.output import as_run, deliver
from cac_explain.importers.ace import STEP_COLUMN, WEIGHTS_COLUMN

if TYPE_CHECKING:
    from cac_explain.export.formats import ExportOptions
    from cac_explain.runs import Run


def export_ace_csv(
    run: Run | str | os.PathLike[str], out: str | os.PathLike[str] | None = None
) -> bytes | Path:
    """The run's weights in ACE's own ``causal_weight.csv`` layout, for ACE's tools."""
    run = as_run(run)
    timeline = run.timeline
    columns = [f"weights[{name}]" for name in run.action_names]
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow([STEP_COLUMN, WEIGHTS_COLUMN])
    for step, row in zip(timeline["step"], timeline[columns].to_numpy(), strict=True):
        writer.writerow([int(step), ", ".join(repr(float(value)) for value in row)])
    return deliver(buffer.getvalue().encode(), out)


def write_ace_csv(run: Run, what: str, fmt: str, out: Any, options: ExportOptions) -> Any:
    """`formats.EXPORTS`' writer of the weights as ACE's causal_weight.csv."""
    return export_ace_csv(run, out)
