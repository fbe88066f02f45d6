"""Paper figures with matplotlib, offline: vector PDF (TrueType fonts), SVG (text as text), PNG.

``timeline_figure`` redraws the paper's Fig. 1 for any run: the causal weight of every action
dimension over training, the detected stages shaded and marked with the paper's symbols, and the
success rate (or the return, where the suite has no success signal) beneath; with ``terms=True``
a panel per reward term between them, the weights of its own fits. ``curves_figure``
draws the evaluation curves. Both use ``matplotlib.figure.Figure`` directly, never pyplot, so no
GUI backend or global figure state is involved (a server thread can draw safely).
"""

from __future__ import annotations

import io
import os
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import pandas as pd

from cac_explain.explain.stages import (
    RETURN_SIGNAL,
    SUCCESS_SIGNAL,
    format_step,
    progress_signals,
    signal_label,
)
from cac_explain.export.formats import FIGURE_FORMATS
from cac_explain.export.output import as_run, check_format, deliver
from cac_explain.export.style import (
    COMPONENT_COLORS,
    STAGE_MARKERS,
    STAGE_SHADES,
    dimension_styles,
)

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from cac_explain.explain import Stage
    from cac_explain.export.formats import ExportOptions
    from cac_explain.runs import Run

Size = Literal["single", "double"]
# Widths of one column of a two-column paper and of the full text width, in inches.
FIGURE_WIDTHS: dict[str, float] = {"single": 3.5, "double": 7.0}
PNG_DPI = 300

# Fonts embedded as TrueType (Type 42) in PDF and PostScript rather than Type 3 bitmaps/outlines
# (publishers reject Type 3); SVG keeps text as <text> so it stays editable and searchable.
# DejaVu Sans ships with matplotlib, so every machine draws the same glyphs. Fixed hash salt and
# no dates make repeated exports byte-identical.
PAPER_STYLE = {
    "pdf.fonttype": 42,
    "ps.fonttype": 42,
    "svg.fonttype": "none",
    "svg.hashsalt": "cac-explain",
    "font.family": "sans-serif",
    "font.sans-serif": ["DejaVu Sans"],
    "font.size": 8,
    "axes.labelsize": 8,
    "axes.titlesize": 8,
    "xtick.labelsize": 7,
    "ytick.labelsize": 7,
    "legend.fontsize": 7,
    "axes.linewidth": 0.6,
    "xtick.major.width": 0.6,
    "ytick.major.width": 0.6,
    "xtick.major.size": 2.5,
    "ytick.major.size": 2.5,
    "lines.linewidth": 1.2,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "savefig.dpi": PNG_DPI,
}
_SAVE_METADATA = {
    "pdf": {"CreationDate": None, "Producer": None},
    "svg": {"Date": None},
    "png": {"Software": None},
}
# Draw a point at every causal interval only while the points stay few enough to read.
MAX_INTERVAL_MARKERS = 40
# Stage symbols sit in headroom at the top of the axes (axes fraction), above the data.
MARKER_HEIGHT = 0.93
HEADROOM = 1.2


@contextmanager
def paper_style() -> Iterator[None]:
    import matplotlib as mpl

    with mpl.rc_context(PAPER_STYLE):
        yield


def step_axis(axes: Axes, bins: int = 6) -> None:
    """Environment steps on the x axis, as 80k / 1.2M."""
    from matplotlib.ticker import FuncFormatter, MaxNLocator

    axes.xaxis.set_major_locator(MaxNLocator(nbins=bins, integer=True))
    axes.xaxis.set_major_formatter(FuncFormatter(lambda value, _: format_step(int(value))))
    axes.set_xlabel("environment steps")


def legend_above(axes: Axes, columns: int) -> None:
    """The dimensions' legend in rows above the weights panel, outside the data."""
    axes.legend(
        loc="lower left",
        bbox_to_anchor=(0.0, 1.04),
        ncols=columns,
        frameon=False,
        handlelength=1.6,
        columnspacing=1.0,
        borderaxespad=0.0,
    )


def shade_stages(axes: Axes, stages: Sequence[Stage], *, with_markers: bool) -> None:
    """Alternating grey bands, one per stage, with the stage's symbol centred above the band."""
    from matplotlib.transforms import blended_transform_factory

    above = blended_transform_factory(axes.transData, axes.transAxes)
    for index, stage in enumerate(stages):
        axes.axvspan(
            stage.start_step,
            stage.end_step,
            color=STAGE_SHADES[index % len(STAGE_SHADES)],
            zorder=0,
            linewidth=0,
        )
        if index:
            axes.axvline(stage.start_step, color="#9A9A9A", linewidth=0.5, zorder=0.5)
        if with_markers:
            axes.plot(
                [(stage.start_step + stage.end_step) / 2],
                [MARKER_HEIGHT],
                marker=STAGE_MARKERS[index % len(STAGE_MARKERS)],
                markersize=6 if STAGE_MARKERS[index % len(STAGE_MARKERS)] == "*" else 4.5,
                color="#333333",
                transform=above,
                clip_on=False,
                zorder=5,
            )


def _progress_series(run: Run) -> tuple[str, pd.DataFrame] | None:
    """Success rate where the suite has one, else the return."""
    metrics = run.metrics
    if not len(metrics):
        return None
    signals = progress_signals(metrics)
    for signal in (SUCCESS_SIGNAL, RETURN_SIGNAL):
        if signal in signals:
            series = pd.to_numeric(metrics[signal], errors="coerce")
            return signal, pd.DataFrame({"step": metrics["step"], "value": series}).dropna()
    return None


def new_figure(width: float, height: float, rows: int, ratios: Sequence[float]) -> Figure:
    """A constrained-layout figure of ``rows`` panels stacked on one step axis."""
    from matplotlib.figure import Figure

    figure = Figure(figsize=(width, height), layout="constrained")
    figure.get_layout_engine().set(h_pad=0.02, w_pad=0.02, hspace=0.04)
    figure.subplots(rows, 1, sharex=True, gridspec_kw={"height_ratios": list(ratios)})
    return figure


def _term_fits(run: Run) -> pd.DataFrame:
    """The run's term fits that have weights; ValueError where it has none."""
    from cac_explain.explain.stages import term_fit_frame

    fits = term_fit_frame(run)
    fits = fits[fits["weight"].notna()]
    if fits.empty:
        raise ValueError(
            f"{run.path} has no reward-term fits to draw (`cac-explain term-weights RUN` fits "
            "a run's checkpoints post hoc)"
        )
    return fits


def _draw_term(
    axes: Axes, fits: pd.DataFrame, term: str, names: Sequence[str], stages: Sequence[Stage]
) -> None:
    """One reward term's weights per action dimension: the training fits as lines with their
    bootstrap bands, the post hoc fits (a checkpoint each) as points with their intervals."""
    styles = dimension_styles(names)
    shade_stages(axes, stages, with_markers=False)
    axes.axhline(1.0, color="#777777", linewidth=0.6, linestyle=(0, (1, 2)), zorder=1)
    for name in names:
        style = styles[name]
        rows = fits[(fits["term"] == term) & (fits["dimension"] == name)]
        training = rows[rows["source"] == "training"]
        if len(training):
            axes.fill_between(
                training["step"],
                training["weight_lo"],
                training["weight_hi"],
                color=style.color,
                alpha=0.18,
                linewidth=0,
                zorder=2,
            )
            axes.plot(training["step"], training["weight"], color=style.color,
                      linestyle=style.linestyle, linewidth=0.9, zorder=3)  # fmt: skip
        posthoc = rows[rows["source"] == "post hoc"]
        if len(posthoc):
            # The interval as drawn from its ends: a percentile interval of the resamples need
            # not hold the estimate, which error bars around it assume.
            axes.vlines(
                posthoc["step"],
                posthoc["weight_lo"],
                posthoc["weight_hi"],
                color=style.color,
                linewidth=0.6,
                zorder=4,
            )
            axes.plot(posthoc["step"], posthoc["weight"], "D", markersize=2.4,
                      color=style.color, zorder=5, clip_on=False)  # fmt: skip
    # The term's name inside its panel: a term name as the y label of each of several short
    # panels runs into its neighbours'.
    axes.text(
        0.01,
        0.96,
        term,
        transform=axes.transAxes,
        ha="left",
        va="top",
        zorder=6,
        bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.8, "pad": 1.0},
    )
    axes.set_ylabel("term weight")


def timeline_figure(
    run: Run | str | os.PathLike[str],
    size: Size = "single",
    stages: Sequence[Stage] | None = None,
    *,
    terms: bool = False,
) -> Figure:
    """Fig. 1 for ``run``: weights per action dimension over steps, stages shaded and marked,
    the task's progress beneath. ``stages`` defaults to ``detect_stages(run)``. ``terms``: a
    panel per reward term under the weights, the weights of that term's fits (training as
    lines with their bands, post hoc as a point per checkpoint); ValueError where the run has
    no term fits."""
    from cac_explain.explain import detect_stages

    run = as_run(run)
    width = FIGURE_WIDTHS[check_size(size)]
    fits = _term_fits(run) if terms else None
    term_names = [] if fits is None else list(dict.fromkeys(fits["term"]))
    stages = detect_stages(run) if stages is None else stages
    progress = _progress_series(run)
    timeline = run.timeline
    names = run.action_names
    styles = dimension_styles(names)
    with paper_style():
        ratios = [2.4, *[1.0] * len(term_names)] + ([1.0] if progress is not None else [])
        height = 3.0 if size == "single" else 2.8
        if progress is None:
            height *= 0.72
        height += 0.9 * len(term_names)
        figure = new_figure(width, height, len(ratios), ratios)
        axes = figure.axes
        weights_axes = axes[0]
        shade_stages(weights_axes, stages, with_markers=True)
        weights_axes.axhline(1.0, color="#777777", linewidth=0.6, linestyle=(0, (1, 2)), zorder=1)
        markers = "o" if len(timeline) <= MAX_INTERVAL_MARKERS else None
        for name in names:
            style = styles[name]
            low, high = f"weights_lo[{name}]", f"weights_hi[{name}]"
            if low in timeline and high in timeline and timeline[low].notna().any():
                # The causal step's bootstrap interval (docs/export.md), where recorded.
                weights_axes.fill_between(
                    timeline["step"],
                    timeline[low],
                    timeline[high],
                    color=style.color,
                    alpha=0.18,
                    linewidth=0,
                    zorder=2,
                )
            weights_axes.plot(
                timeline["step"],
                timeline[f"weights[{name}]"],
                color=style.color,
                linestyle=style.linestyle,
                marker=markers,
                markersize=2.2,
                label=name,
                zorder=3,
            )
        weights_axes.set_ylabel("causal weight")
        shown = [f"weights{b}[{n}]" for n in names for b in ("", "_hi")]
        top = float(
            np.nanmax(timeline[[c for c in shown if c in timeline]].to_numpy(), initial=1.0)
        )
        weights_axes.set_ylim(0, top * HEADROOM)
        legend_above(weights_axes, min(len(names), 2 if size == "single" else 4))
        for term_axes, term in zip(axes[1:], term_names, strict=False):
            _draw_term(term_axes, fits, term, names, stages)
        if progress is not None:
            signal, series = progress
            progress_axes = axes[-1]
            shade_stages(progress_axes, stages, with_markers=False)
            progress_axes.plot(
                series["step"],
                series["value"],
                color="#222222",
                marker="o" if len(series) <= MAX_INTERVAL_MARKERS else None,
                markersize=2.2,
                zorder=3,
            )
            progress_axes.set_ylabel(signal_label(signal))
            if signal == SUCCESS_SIGNAL:
                progress_axes.set_ylim(-0.05, 1.08)
                progress_axes.set_yticks([0, 0.5, 1])
        step_axis(axes[-1])
        limit_steps(figure, timeline["step"], stages)
        figure.align_ylabels(axes)
    return figure


def curves_figure(run: Run | str | os.PathLike[str], size: Size = "single") -> Figure:
    """Evaluation curves: return, success rate (where the suite has one) and the mean per-step
    reward components, stages shaded."""
    from cac_explain.explain import detect_stages

    run = as_run(run)
    width = FIGURE_WIDTHS[check_size(size)]
    metrics = run.metrics
    signals = progress_signals(metrics) if len(metrics) else []
    components = [s for s in signals if s not in (SUCCESS_SIGNAL, RETURN_SIGNAL)]
    panels = [s for s in (RETURN_SIGNAL, SUCCESS_SIGNAL) if s in signals]
    if components:
        panels.append("components")
    if not panels:
        raise ValueError(f"{run.path} has no evaluation records to draw")
    stages = detect_stages(run)
    markers = "o" if len(metrics) <= MAX_INTERVAL_MARKERS else None
    with paper_style():
        figure = new_figure(width, 1.25 * len(panels) + 0.5, len(panels), [1.0] * len(panels))
        for axes, panel in zip(figure.axes, panels, strict=True):
            shade_stages(axes, stages, with_markers=axes is figure.axes[0])
            if panel == "components":
                for i, component in enumerate(components):
                    axes.plot(metrics["step"], metrics[component], marker=markers,
                              markersize=2.2, color=COMPONENT_COLORS[i % len(COMPONENT_COLORS)],
                              label=signal_label(component), zorder=3)  # fmt: skip
                axes.set_ylabel("reward component\n(mean per step)")
                axes.legend(loc="best", frameon=False, ncols=2 if size == "single" else 3)
            else:
                axes.plot(metrics["step"], metrics[panel], color="#222222", marker=markers,
                          markersize=2.2, zorder=3)  # fmt: skip
                axes.set_ylabel(signal_label(panel))
                if panel == SUCCESS_SIGNAL:
                    axes.set_ylim(-0.05, 1.05)
                    axes.set_yticks([0, 0.5, 1])
            if axes is figure.axes[0]:
                low, high = axes.get_ylim()
                axes.set_ylim(low, low + (high - low) * HEADROOM)
        step_axis(figure.axes[-1])
        limit_steps(figure, metrics["step"], stages)
        figure.align_ylabels(figure.axes)
    return figure


def limit_steps(figure: Figure, steps: pd.Series, stages: Sequence[Stage]) -> None:
    """The step axis from the first step (or stage) to the last."""
    low = min([int(steps.min())] + [s.start_step for s in stages]) if len(steps) else 0
    high = max([int(steps.max())] + [s.end_step for s in stages]) if len(steps) else 1
    figure.axes[0].set_xlim(low, max(high, low + 1))


def check_size(size: str) -> str:
    """``size`` if it is a figure width this module knows; a clear error if not."""
    if size not in FIGURE_WIDTHS:
        raise ValueError(f"size is one of {', '.join(FIGURE_WIDTHS)}; not {size!r}")
    return size


def figure_bytes(figure: Figure, fmt: str) -> bytes:
    """``figure`` encoded as pdf, svg or png (300 dpi), in the paper style."""
    fmt = check_format(fmt, FIGURE_FORMATS, "a figure")
    buffer = io.BytesIO()
    with paper_style():
        figure.savefig(buffer, format=fmt, dpi=PNG_DPI, metadata=_SAVE_METADATA[fmt])
    return buffer.getvalue()


def export_figure(
    run: Run | str | os.PathLike[str],
    fmt: str = "pdf",
    out: str | os.PathLike[str] | None = None,
    size: Size = "single",
    *,
    what: Literal["timeline", "curves", "terms"] = "timeline",
) -> bytes | Path:
    """The paper figure (``what="timeline"``; ``"terms"``: with its reward-term panels) or the
    evaluation curves as pdf, svg or png, at single- or double-column width: bytes, or the
    path written."""
    fmt = check_format(fmt, FIGURE_FORMATS, "a figure")
    if what in ("timeline", "terms"):
        figure = timeline_figure(run, size, terms=what == "terms")
    elif what == "curves":
        figure = curves_figure(run, size)
    else:
        raise ValueError(f"a figure shows the timeline, the terms or the curves; not {what!r}")
    return deliver(figure_bytes(figure, fmt), out)


def write_figure(run: Run, what: str, fmt: str, out: Any, options: ExportOptions) -> Any:
    """`formats.EXPORTS`' writer of the timeline's (with or without the reward terms) or the
    curves' paper figure."""
    return export_figure(run, fmt, out, options.size, what=what)
