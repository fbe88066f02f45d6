"""The timeline, the metrics, the stages and the reward terms' weights as CSV, JSON or Parquet.

Long format (the default) has one row per (step, dimension), (step, metric) or (step, term,
dimension): the shape that plotting libraries and spreadsheets pivot from. Wide format has one
row per step (per step and term) with a column per dimension, named as ``Run.timeline`` names
them (``weights[gripper effort]``).
"""

from __future__ import annotations

import io
import json
import math
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import pandas as pd

from cac_explain.export.formats import STAGE_FORMATS, TABLE_FORMATS
from cac_explain.export.output import as_run, check_format, deliver, run_summary

if TYPE_CHECKING:
    from cac_explain.export.formats import ExportOptions
    from cac_explain.runs import Run

Layout = Literal["long", "wide"]
# Parquet schema-metadata key holding the run summary (JSON).
PARQUET_METADATA_KEY = b"cac_explain"


def timeline_table(run: Run, layout: Layout = "long") -> pd.DataFrame:
    """Long: step, dimension, kind (action | observation), weight, coefficient. Wide: one row
    per causal interval, every field of the record (lists as JSON text)."""
    if layout == "long":
        frame = run.timeline_long()
        frame["kind"] = frame["kind"].astype(str)
        return frame
    return _lists_as_json(run.timeline)


def metrics_table(run: Run, layout: Layout = "long") -> pd.DataFrame:
    """Long: step, stream (eval | train), metric, value, for every numeric scalar the trainer
    logged. Wide: one row per step, columns ``eval/<metric>`` and ``train/<metric>``."""
    streams = {"eval": _numeric(run.metrics), "train": _numeric(run.train_scalars)}
    if layout == "wide":
        wide = None
        for stream, frame in streams.items():
            frame = frame.rename(columns={c: f"{stream}/{c}" for c in frame if c != "step"})
            wide = frame if wide is None else wide.merge(frame, on="step", how="outer")
        return wide.sort_values("step", ignore_index=True)
    parts = [
        frame.melt(id_vars="step", var_name="metric", value_name="value").assign(stream=stream)
        for stream, frame in streams.items()
        if len(frame.columns) > 1
    ]
    columns = {"step": "int64", "stream": "object", "metric": "object", "value": "float64"}
    if not parts:
        return pd.DataFrame({name: pd.Series(dtype=dtype) for name, dtype in columns.items()})
    long = pd.concat(parts, ignore_index=True)[list(columns)].dropna(subset=["value"])
    return long.sort_values(["stream", "metric", "step"], ignore_index=True)


def stages_table(run: Run) -> pd.DataFrame:
    """One row per stage: span, sentence, dominant dimensions (``; ``-joined), per dimension its
    mean weight and previous mean, per progress signal its start and end value, and the stage's
    success counted over all its evaluations and training episodes (NaN where the run has
    none)."""
    from cac_explain.explain import detect_stages

    rows = []
    for index, stage in enumerate(detect_stages(run)):
        row: dict[str, Any] = {
            "stage": index + 1,
            "start_step": stage.start_step,
            "end_step": stage.end_step,
            "sentence": stage.sentence,
            "dominant": "; ".join(stage.dominant),
        }
        for name, (before, after) in stage.changes.items():
            row[f"weight[{name}]"] = after
            row[f"previous_weight[{name}]"] = before
        for signal, (start, end) in stage.progress.items():
            row[f"start[{signal}]"] = start
            row[f"end[{signal}]"] = end
        evaluation = stage.evaluation_success or (None, None)
        training = stage.training_success or (None, None)
        row["evaluation_success"], row["evaluations"] = evaluation
        row["training_successes"], row["training_episodes"] = training
        rows.append(row)
    return pd.DataFrame(rows, columns=None if rows else ["stage", "start_step", "end_step"])


# A term fit's per-dimension columns of the long table and the record fields the wide one names
# them by, as `Run.timeline` names the total's.
_TERM_FIELDS = {
    "weight": "weights",
    "weight_lo": "weights_lo",
    "weight_hi": "weights_hi",
    "coefficient": "action_coefficients",
    "coefficient_lo": "action_coefficients_lo",
    "coefficient_hi": "action_coefficients_hi",
}


def terms_table(run: Run, layout: Layout = "long") -> pd.DataFrame:
    """The reward terms' fits (`Run.term_weights` with each fit's `ci_level`). Long: one row per
    (step, term, action dimension, source): weight, coefficient, their intervals, the interval
    level, the term's variance share, its fallback reason. Wide: one row per fit (step, term,
    source), columns ``weights[<action>]``, ``action_coefficients_lo[<action>]``, ... An empty
    table with its header where the run has no term fits."""
    from cac_explain.explain.stages import term_fit_frame

    frame = term_fit_frame(run)
    if layout == "long":
        return frame
    keys = ["step", "term", "source"]
    wide = frame.drop_duplicates(keys)[keys].reset_index(drop=True)
    # The reader writes every fit as one row per action dimension, in the run's order: the rows
    # of one dimension line up with the fits.
    for column, field in _TERM_FIELDS.items():
        for name in run.action_names:
            wide[f"{field}[{name}]"] = frame.loc[frame["dimension"] == name, column].to_numpy()
    per_fit = frame.drop_duplicates(keys).reset_index(drop=True)
    for column in ("ci_level", "variance_share", "fallback_reason"):
        wide[column] = per_fit[column]
    return wide


def _numeric(frame: pd.DataFrame) -> pd.DataFrame:
    keep = ["step"] + [
        c
        for c in frame.columns
        if c != "step" and pd.api.types.is_numeric_dtype(frame[c]) and frame[c].dtype != bool
    ]
    return frame[keep].astype({c: "float64" for c in keep if c != "step"})


def _lists_as_json(frame: pd.DataFrame) -> pd.DataFrame:
    frame = frame.copy()
    for column in frame.columns:
        if frame[column].map(lambda v: isinstance(v, list | dict)).any():
            frame[column] = frame[column].map(
                lambda v: json.dumps(v) if isinstance(v, list | dict) else v
            )
    return frame


def _json_ready(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if hasattr(value, "item"):  # numpy scalars
        return _json_ready(value.item())
    return value


def encode_table(frame: pd.DataFrame, fmt: str, run: Run, **extra: Any) -> bytes:
    """``frame`` as CSV, Parquet (run summary in the schema metadata) or a JSON object
    ``{"run": ..., **extra, "rows": [...]}`` (NaN as null)."""
    return encode_frame(frame, fmt, {"run": run_summary(run)}, **extra)


def encode_frame(frame: pd.DataFrame, fmt: str, summary: dict[str, Any], **extra: Any) -> bytes:
    """``frame`` as CSV, Parquet (``summary``'s one value in the schema metadata) or a JSON
    object ``{**summary, **extra, "rows": [...]}`` (NaN as null). ``summary`` holds one key
    (what the rows are of: ``run``, ``group``)."""
    if fmt == "csv":
        return frame.to_csv(index=False).encode()
    if fmt == "parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq

        (described,) = summary.values()
        table = pa.Table.from_pandas(frame, preserve_index=False)
        metadata = dict(table.schema.metadata or {})
        metadata[PARQUET_METADATA_KEY] = json.dumps(described).encode()
        buffer = io.BytesIO()
        pq.write_table(table.replace_schema_metadata(metadata), buffer)
        return buffer.getvalue()
    rows = [
        {key: _json_ready(value) for key, value in row.items()}
        for row in frame.to_dict(orient="records")
    ]
    document = {**summary, **extra, "rows": rows}
    return (json.dumps(document, indent=1, allow_nan=False) + "\n").encode()


def export_timeline(
    run: Run | str | os.PathLike[str],
    fmt: str = "csv",
    out: str | os.PathLike[str] | None = None,
    *,
    layout: Layout = "long",
) -> bytes | Path:
    """The causal-weight timeline as csv, json or parquet: bytes, or the path written."""
    run = as_run(run)
    fmt = check_format(fmt, TABLE_FORMATS, "the timeline (as data)")
    data = encode_table(timeline_table(run, layout), fmt, run, layout=layout)
    return deliver(data, out)


def export_metrics(
    run: Run | str | os.PathLike[str],
    fmt: str = "csv",
    out: str | os.PathLike[str] | None = None,
    *,
    layout: Layout = "long",
) -> bytes | Path:
    """Evaluation and training scalars as csv, json or parquet: bytes, or the path written."""
    run = as_run(run)
    fmt = check_format(fmt, TABLE_FORMATS, "the metrics (as data)")
    data = encode_table(metrics_table(run, layout), fmt, run, layout=layout)
    return deliver(data, out)


def export_stages(
    run: Run | str | os.PathLike[str],
    fmt: str = "json",
    out: str | os.PathLike[str] | None = None,
) -> bytes | Path:
    """The detected stages: json (``Stage.to_record()`` per stage), csv / parquet (one row per
    stage) or txt (one sentence per line)."""
    from cac_explain.explain import detect_stages

    run = as_run(run)
    fmt = check_format(fmt, STAGE_FORMATS, "the stages")
    if fmt == "txt":
        data = "".join(f"{stage.sentence}\n" for stage in detect_stages(run)).encode()
    elif fmt == "json":
        document = {
            "run": run_summary(run),
            "stages": [stage.to_record() for stage in detect_stages(run)],
        }
        data = (json.dumps(document, indent=1, allow_nan=False) + "\n").encode()
    else:
        data = encode_table(stages_table(run), fmt, run)
    return deliver(data, out)


def export_terms(
    run: Run | str | os.PathLike[str],
    fmt: str = "csv",
    out: str | os.PathLike[str] | None = None,
    *,
    layout: Layout = "long",
) -> bytes | Path:
    """The reward terms' fits (`terms_table`) as csv, json (with the task's declaration,
    ``reward_terms``) or parquet: bytes, or the path written."""
    run = as_run(run)
    fmt = check_format(fmt, TABLE_FORMATS, "the reward terms (as data)")
    table = terms_table(run, layout)
    data = encode_table(table, fmt, run, layout=layout, reward_terms=run.reward_terms)
    return deliver(data, out)


def write_timeline(run: Run, what: str, fmt: str, out: Any, options: ExportOptions) -> Any:
    """`formats.EXPORTS`' writer of the timeline as a table."""
    return export_timeline(run, fmt, out, layout=options.layout)


def write_metrics(run: Run, what: str, fmt: str, out: Any, options: ExportOptions) -> Any:
    """`formats.EXPORTS`' writer of the curves (evaluation and train scalars) as a table."""
    return export_metrics(run, fmt, out, layout=options.layout)


def write_stages(run: Run, what: str, fmt: str, out: Any, options: ExportOptions) -> Any:
    """`formats.EXPORTS`' writer of the stages as a table or in words."""
    return export_stages(run, fmt, out)


def write_terms(run: Run, what: str, fmt: str, out: Any, options: ExportOptions) -> Any:
    """`formats.EXPORTS`' writer of the reward terms' fits as a table."""
    return export_terms(run, fmt, out, layout=options.layout)
