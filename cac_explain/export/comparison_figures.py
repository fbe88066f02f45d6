"""A comparison of runs (``cac_explain.compare``) as paper figures and tables.

- ``comparison_curves_figure``: success rate and return against steps per task, one line per
  variant with its bootstrap band over seeds;
- ``aggregates_figure``: the paper's Fig. 4, Median / IQM / Mean / Optimality Gap per variant
  with stratified bootstrap intervals (rliable's interval-estimate plot);
- ``compute_time_figure``: the paper's Fig. 8, training hours per task and variant;
- ``comparison_tables``: the same numbers as DataFrames (CSV, JSON, Parquet).
"""

from __future__ import annotations

import io
import json
import os
from pathlib import Path
from typing import TYPE_CHECKING

import pandas as pd

from cac_explain.compare.aggregates import AGGREGATES, HIGHER_IS_BETTER
from cac_explain.compare.comparison import CURVE_METRICS, RATE_METRICS, TABLES
from cac_explain.explain.stages import format_step
from cac_explain.export.figures import (
    FIGURE_FORMATS,
    FIGURE_WIDTHS,
    figure_bytes,
    paper_style,
    step_axis,
)
from cac_explain.export.output import check_format, deliver
from cac_explain.export.style import OKABE_ITO
from cac_explain.export.tables import TABLE_FORMATS

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from cac_explain.compare import Comparison

COMPARISON_FIGURES = ("curves", "aggregates", "compute-time")
COMPARISON_TABLES = TABLES
BAND_ALPHA = 0.2


class NothingToDraw(ValueError):
    """The compared runs lack what a figure shows (say, no run logged its training time)."""


def budget_text(comparison: Comparison) -> str:
    """Where the final scores were taken: one budget, or the range of the tasks' budgets."""
    steps = sorted(set(comparison.budget_steps.values()))
    if len(steps) == 1:
        return f"at {format_step(steps[0])} steps"
    return f"at each task's budget, {format_step(steps[0])}-{format_step(steps[-1])} steps"


def variant_colors(variants: list[str]) -> dict[str, str]:
    """A fixed colour per variant (sorted), the same in every comparison figure."""
    return {v: OKABE_ITO[i % len(OKABE_ITO)] for i, v in enumerate(sorted(variants))}


def new_figure(width: float, height: float) -> Figure:
    from matplotlib.figure import Figure

    return Figure(figsize=(width, height), layout="constrained")


def comparison_curves_figure(comparison: Comparison, size: str = "double") -> Figure:
    """One row per task, a column per metric the runs report (success rate, training-episode
    success, return)."""
    curves = comparison.curves
    if curves.empty:
        raise NothingToDraw("the compared runs have no evaluations to draw")
    tasks = comparison.tasks
    metrics = [m for m in CURVE_METRICS if (curves["metric"] == m).any()]
    colors = variant_colors(comparison.variants)
    with paper_style():
        figure = new_figure(FIGURE_WIDTHS[size], 1.45 * len(tasks) + 0.45)
        grid = figure.subplots(len(tasks), len(metrics), squeeze=False, sharex="row")
        for row, task_id in enumerate(tasks):
            for column, metric in enumerate(metrics):
                axes = grid[row][column]
                mine = curves[(curves["task_id"] == task_id) & (curves["metric"] == metric)]
                for variant, curve in mine.groupby("variant"):
                    color = colors[variant]
                    seeds = int(curve["n_seeds"].iloc[0])
                    band = curve["interval"].iloc[0]
                    axes.plot(curve["step"], curve["mean"], color=color,
                              label=f"{variant} (n={seeds} seeds; band: {band})")  # fmt: skip
                    axes.fill_between(curve["step"], curve["low"], curve["high"], color=color,
                                      alpha=BAND_ALPHA, linewidth=0)  # fmt: skip
                axes.set_title(task_id, loc="left")
                axes.set_ylabel(CURVE_METRICS[metric])
                if metric in RATE_METRICS:
                    axes.set_ylim(-0.05, 1.05)
                step_axis(axes, bins=5)
                if mine.empty:
                    axes.text(0.5, 0.5, "no data", transform=axes.transAxes, ha="center")
        for axes in grid[-1]:
            axes.set_xlabel("environment steps")
        handles, labels = [], []
        for axes in grid.flat:
            for handle, label in zip(*axes.get_legend_handles_labels(), strict=True):
                if label not in labels:
                    handles.append(handle)
                    labels.append(label)
        figure.legend(handles, labels, loc="outside upper center", ncols=min(len(labels), 4),
                      frameon=False)  # fmt: skip
    return figure


def aggregates_figure(comparison: Comparison, size: str = "double") -> Figure:
    """Fig. 4: per metric a panel, per variant a bar spanning its interval, a tick at the
    point estimate."""
    aggregates = comparison.aggregates
    if aggregates.empty:
        raise NothingToDraw("no aggregate metrics: no task has scores from every variant")
    variants = sorted(aggregates["variant"].unique())
    colors = variant_colors(comparison.variants)
    label = "success rate" if comparison.score_metric == "success_rate" else "normalised return"
    with paper_style():
        figure = new_figure(FIGURE_WIDTHS[size], 0.35 * len(variants) + 0.9)
        panels = figure.subplots(1, len(AGGREGATES), sharey=True, squeeze=False)[0]
        for axes, metric in zip(panels, AGGREGATES, strict=True):
            rows = aggregates[aggregates["metric"] == metric].set_index("variant")
            for position, variant in enumerate(variants):
                if variant not in rows.index:
                    continue
                row = rows.loc[variant]
                axes.barh(position, row["high"] - row["low"], left=row["low"], height=0.6,
                          color=colors[variant], alpha=0.75)  # fmt: skip
                axes.vlines(row["estimate"], position - 0.3, position + 0.3, color="black",
                            linewidth=1.2)  # fmt: skip
            # Padding keeps a zero-width interval (one run per task) visible at the axis edge.
            low, high = rows["low"].min(), rows["high"].max()
            pad = max(0.05, 0.1 * (high - low))
            axes.set_xlim(max(low - pad, -0.02), min(high + pad, 1.02))
            axes.set_title(f"{metric} {'↑' if HIGHER_IS_BETTER[metric] else '↓'}")
            axes.set_yticks(range(len(variants)), variants)
            axes.grid(axis="x", linewidth=0.4, alpha=0.5)
        intervals = ", ".join(sorted(aggregates["interval"].unique()))
        figure.supxlabel(
            f"final {label} ({budget_text(comparison)}) "
            f"(bars: {intervals}, stratified over tasks; "
            "↑ higher is better, ↓ lower is better)",
            fontsize=7,
        )
    return figure


def compute_time_figure(comparison: Comparison, size: str = "double") -> Figure:
    """Fig. 8: training wall time per task, a bar per variant (mean over its runs, the
    standard deviation as an error bar where there are several)."""
    table = comparison.compute_time.dropna(subset=["wall_hours"])
    if table.empty:
        raise NothingToDraw("the compared runs logged no training time")
    tasks = sorted(table["task_id"].unique())
    variants = sorted(table["variant"].unique())
    colors = variant_colors(comparison.variants)
    width = 0.8 / len(variants)
    with paper_style():
        figure = new_figure(FIGURE_WIDTHS[size], 2.2)
        axes = figure.subplots()
        for index, variant in enumerate(variants):
            mine = table[table["variant"] == variant].set_index("task_id").reindex(tasks)
            positions = [t + (index - (len(variants) - 1) / 2) * width for t in range(len(tasks))]
            axes.bar(positions, mine["wall_hours"], width=width * 0.95, color=colors[variant],
                     yerr=mine["wall_hours_std"].fillna(0), capsize=2, label=variant,
                     error_kw={"linewidth": 0.6})  # fmt: skip
        crowded = len(tasks) > 4
        axes.set_xticks(
            range(len(tasks)),
            [t.split("/", 1)[-1] for t in tasks],
            rotation=30 if crowded else 0,
            ha="right" if crowded else "center",
        )
        axes.set_ylabel("training time (hours)")
        figure.legend(loc="outside upper center", frameon=False, ncols=min(len(variants), 4))
    return figure


FIGURE_BUILDERS = {
    "curves": comparison_curves_figure,
    "aggregates": aggregates_figure,
    "compute-time": compute_time_figure,
}


def comparison_figure_bytes(
    comparison: Comparison, what: str, fmt: str = "pdf", size: str = "double"
) -> bytes:
    if what not in FIGURE_BUILDERS:
        raise ValueError(
            f"a comparison figure is one of {', '.join(FIGURE_BUILDERS)}; not {what!r}"
        )
    if size not in FIGURE_WIDTHS:
        raise ValueError(f"size is one of {', '.join(FIGURE_WIDTHS)}; not {size!r}")
    fmt = check_format(fmt, FIGURE_FORMATS, "a figure")
    return figure_bytes(FIGURE_BUILDERS[what](comparison, size), fmt)


def comparison_table_bytes(comparison: Comparison, table: str, fmt: str = "csv") -> bytes:
    """One of the comparison's tables as csv, json (records, with the settings) or parquet."""
    if table not in COMPARISON_TABLES:
        raise ValueError(
            f"a comparison table is one of {', '.join(COMPARISON_TABLES)}; not {table!r}"
        )
    fmt = check_format(fmt, TABLE_FORMATS, "a table")
    frame: pd.DataFrame = getattr(comparison, table)
    if fmt == "csv":
        return frame.to_csv(index=False).encode()
    if fmt == "json":
        record = comparison.summary_record()
        document = {
            key: record[key] for key in ("score_metric", "budget_steps", "settings", "warnings")
        }
        document[table] = comparison.table_records(table)
        return json.dumps(document, indent=1).encode()
    buffer = io.BytesIO()
    frame.to_parquet(buffer, index=False)
    return buffer.getvalue()


def export_comparison(
    comparison: Comparison,
    out_dir: str | os.PathLike[str],
    *,
    table_formats: tuple[str, ...] = ("csv",),
    figure_formats: tuple[str, ...] = ("pdf",),
    size: str = "double",
) -> list[Path]:
    """Every table and every figure the comparison can draw into ``out_dir``; the paths written.
    A figure with nothing to draw (say, no training time logged) is skipped."""
    for fmt in table_formats:
        check_format(fmt, TABLE_FORMATS, "a table")
    for fmt in figure_formats:
        check_format(fmt, FIGURE_FORMATS, "a figure")
    out = Path(out_dir)
    written = []
    for table in COMPARISON_TABLES:
        for fmt in table_formats:
            data = comparison_table_bytes(comparison, table, fmt)
            written.append(deliver(data, out / f"{table}.{fmt}"))
    for what in FIGURE_BUILDERS:
        for fmt in figure_formats:
            try:
                data = comparison_figure_bytes(comparison, what, fmt, size)
            except NothingToDraw:
                continue
            written.append(deliver(data, out / f"{what}.{fmt}"))
    return [Path(p) for p in written]
