"""The official ACE code's ``causal_weight.csv`` as a run directory (`import-ace`); the way back
is the ``ace-csv`` export (`export/ace.py`).

ACE's ``main.py`` writes a header ``Time Step,Causal Weights`` and then, at each causal step, the
step and the weight vector joined into one string (``', '.join(map(str, causal_weight))``, so the
CSV writer quotes it). Forks write ``str(ndarray)`` instead (``[0.98 1.02 ...]``): brackets and
any mix of commas and blanks are accepted. ACE writes its row inside the update loop, so with
``updates_per_step > 1`` the same step can appear more than once; the last row of a step is the
weight the agent went on with, and is the one kept.
"""

from __future__ import annotations

import csv
import os
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from cac_explain.runs.config import ACE_CSV_SOURCE, ImportedRunConfig

STEP_COLUMN = "Time Step"
WEIGHTS_COLUMN = "Causal Weights"
IMPORT_METHOD = "ace-import"
_SEPARATORS = re.compile(r"[\s,;]+")


class AceFormatError(ValueError):
    """The file is not an ACE ``causal_weight.csv`` (names the line at fault)."""


def parse_weight_vector(text: str) -> list[float]:
    """``"0.98, 1.02"``, ``"[0.98 1.02]"`` or ``"[0.98, 1.02]"`` -> [0.98, 1.02]."""
    parts = [part for part in _SEPARATORS.split(text.strip().strip("[]()")) if part]
    return [float(part) for part in parts]


def read_ace_csv(path: str | os.PathLike[str]) -> tuple[list[int], np.ndarray]:
    """Steps (increasing, one per step) and weights (rows, action dimensions) of an ACE CSV."""
    rows: dict[int, list[float]] = {}
    with open(path, newline="", encoding="utf-8") as handle:
        reader = csv.DictReader(handle)
        missing = {STEP_COLUMN, WEIGHTS_COLUMN} - set(reader.fieldnames or ())
        if missing:
            raise AceFormatError(f"{path}: no {', '.join(sorted(missing))} column")
        for row in reader:
            line = reader.line_num
            try:
                step = int(float(row[STEP_COLUMN]))
                weights = parse_weight_vector(row[WEIGHTS_COLUMN] or "")
            except (TypeError, ValueError) as error:
                raise AceFormatError(f"{path}:{line}: {error}") from None
            if not weights or not all(np.isfinite(weights)):
                raise AceFormatError(f"{path}:{line}: no finite weight vector")
            if rows and len(weights) != len(next(iter(rows.values()))):
                raise AceFormatError(f"{path}:{line}: {len(weights)} weights, not as before")
            rows[step] = weights
    if not rows:
        raise AceFormatError(f"{path}: no causal-weight rows")
    steps = sorted(rows)
    return steps, np.array([rows[step] for step in steps], dtype=np.float64)


def import_ace_csv(
    csv_path: str | os.PathLike[str],
    run_dir: str | os.PathLike[str],
    *,
    task_id: str | None = None,
    action_names: Sequence[str] | None = None,
    seed: int = 0,
) -> Path:
    """Write the ACE CSV as a new run in ``run_dir`` (readable by ``open_run``); returns it.

    Dimension names come from ``action_names``, else from the task registry when ``task_id`` is
    given, else ``a0 .. a{N-1}``. ACE logs neither observations' coefficients nor evaluations,
    so the run has a weight timeline only and no observation names.
    """
    from cac_explain.runs import RunWriter

    steps, weights = read_ace_csv(csv_path)
    dimensions = weights.shape[1]
    if action_names is None and task_id is not None:
        from cac_explain.envs import task_spec

        action_names = list(task_spec(task_id).action_names)
    names = list(action_names) if action_names is not None else [f"a{i}" for i in range(dimensions)]
    if len(names) != dimensions:
        raise AceFormatError(
            f"{csv_path} has {dimensions} weights per row but {len(names)} action names {names}"
        )
    intervals = np.diff(steps)
    config = ImportedRunConfig(
        source=ACE_CSV_SOURCE,
        provenance="imported from the ACE code's causal_weight.csv: the weights ACE applied "
        "in its training, without evaluations or policies",
        source_files=(Path(csv_path).name,),
        weights_applied=True,
        causal_interval=int(np.median(intervals)) if len(intervals) else steps[0],
    )
    with RunWriter.create(
        run_dir,
        task_id=task_id or "ace/unknown",
        algo="ace",
        config=config.to_dict(),
        seed=seed,
        action_names=names,
        observation_names=[],
    ) as writer:
        for step, row in zip(steps, weights, strict=True):
            writer.append_timeline({"step": step, "weights": row, "method": IMPORT_METHOD})
    return Path(run_dir)
