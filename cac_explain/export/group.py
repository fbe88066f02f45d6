"""A group of seeds exported for a paper: the runs of one task and variant (`explain.groups`), one
per seed, as one figure, one table or the stages in words.

The figure: each action dimension's mean weight over seeds with its band (the seeds' range below
`compare.aggregates.MIN_SEEDS_FOR_CI` seeds, a bootstrap interval with seeds resampled from there
on; the axis label says which) and every seed's own weights as a thin line, the group's stages
shaded and marked with "k/n", the number of seeds whose own stages show the change that opens the
stage; beneath, the evaluations' and the training episodes' success over seeds (the return where
the task has no success), each with its band. A paper that shows one seed's weights shows a draw;
this shows what the seeds share and how far apart they are.

The group of a run is the runs of its task and variant in its own folder (a study's layout: one
folder, one run per seed); a server passes the runs it serves (`seed_group_of`).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from cac_explain.explain.groups import (
    MIN_GROUP_RUNS,
    TRAINING_SUCCESS,
    GroupStage,
    GroupTimeline,
    SeedSeries,
    group_members,
    group_progress,
    group_stages,
    group_timeline,
    seed_series,
)
from cac_explain.explain.stages import RETURN_SIGNAL, SUCCESS_SIGNAL, signal_label
from cac_explain.export.figures import (
    FIGURE_FORMATS,
    FIGURE_WIDTHS,
    HEADROOM,
    MARKER_HEIGHT,
    Size,
    check_size,
    figure_bytes,
    legend_above,
    limit_steps,
    new_figure,
    paper_style,
    shade_stages,
    step_axis,
)
from cac_explain.export.formats import GROUP_FORMATS
from cac_explain.export.output import as_run, check_format, deliver
from cac_explain.export.style import dimension_styles
from cac_explain.export.tables import encode_frame

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from cac_explain.export.formats import ExportOptions
    from cac_explain.runs import Run


@dataclass(frozen=True)
class SeedGroup:
    """A run's group: its runs by seed, their series, the mean timeline and its stages."""

    task_id: str
    variant: str
    runs: list[Run]
    series: list[SeedSeries]
    timeline: GroupTimeline
    stages: list[GroupStage]

    @property
    def action_names(self) -> list[str]:
        return list(self.runs[0].action_names)

    @property
    def seeds(self) -> list[int | None]:
        return [one.seed for one in self.series]

    def summary(self) -> dict[str, Any]:
        """What the group is, JSON-able, without a path of this machine."""
        return {
            "task_id": self.task_id,
            "variant": self.variant,
            "runs": [one.run_id for one in self.series],
            "seeds": self.seeds,
            "band_level": self.timeline.level,
            "band": self.timeline.interval,
            "weights_applied": self.runs[0].weights_applied,
        }


def seed_group(run: Run | str | os.PathLike[str]) -> SeedGroup:
    """The group of ``run``: the runs of its task and variant in its folder, by seed."""
    from cac_explain.runs import find_runs, open_run

    run = as_run(run)
    own = Path(run.path).resolve()
    runs = [run if path.resolve() == own else open_run(path) for path in find_runs(own.parent)]
    ids = [Path(one.path).name for one in runs]
    group = next(
        g for g in group_members(runs, ids) if own in {runs[i].path.resolve() for i in g.members}
    )
    return seed_group_of([runs[i] for i in group.members])


def seed_group_of(runs: Sequence[Run]) -> SeedGroup:
    """The group of ``runs``, which must be one task and variant (one run per seed); each is
    named by its directory's name. Runs without a causal interval yet are left out."""
    ids = [Path(run.path).name for run in runs]
    found = group_members(list(runs), ids)
    if len(found) != 1:
        kinds = ", ".join(f"{g.task_id} {g.variant}" for g in found) or "none"
        raise ValueError(f"a group is one task and variant; these runs are {kinds}")
    (group,) = found
    members = [(runs[i], ids[i]) for i in group.members if len(runs[i].timeline)]
    if not members:
        raise ValueError(f"no run of the group {group.task_id} {group.variant} has a causal "
                         "interval yet")  # fmt: skip
    series = [seed_series(run, run_id) for run, run_id in members]
    timeline = group_timeline(series)
    return SeedGroup(
        task_id=group.task_id,
        variant=group.variant,
        runs=[run for run, _ in members],
        series=series,
        timeline=timeline,
        stages=group_stages(series, list(members[0][0].action_names), timeline=timeline),
    )


def group_table(group: SeedGroup) -> pd.DataFrame:
    """One row per (causal step, action dimension): the mean weight over seeds, its band, and
    each seed's weight (``seed <n>`` columns)."""
    timeline = group.timeline
    rows = []
    for s, step in enumerate(timeline.steps):
        for d, name in enumerate(group.action_names):
            row: dict[str, Any] = {
                "step": int(step),
                "dimension": name,
                "mean": float(timeline.mean[s, d]),
                "low": float(timeline.low[s, d]),
                "high": float(timeline.high[s, d]),
            }
            for one, weights in zip(group.series, timeline.per_seed, strict=True):
                row[f"seed {one.seed}"] = float(weights[s, d])
            rows.append(row)
    return pd.DataFrame(rows)


def group_text(group: SeedGroup) -> str:
    """The group's stages in words, one per line, under a line naming the group."""
    seeds = ", ".join(str(seed) for seed in group.seeds)
    count = len(group.series)
    head = f"{group.task_id} {group.variant}: {count} seed{'' if count == 1 else 's'} ({seeds})"
    return "".join(f"{line}\n" for line in [head, *(stage.sentence for stage in group.stages)])


def _progress_bands(group: SeedGroup) -> tuple[str, list[tuple[str, tuple]]] | None:
    """The progress panel's signal and its bands over seeds (`group_progress`, each computed
    once): the evaluations' and the training episodes' success, else the return."""
    for signal, metrics in ((SUCCESS_SIGNAL, (SUCCESS_SIGNAL, TRAINING_SUCCESS)),
                            (RETURN_SIGNAL, (RETURN_SIGNAL,))):  # fmt: skip
        bands = [(metric, group_progress(group.series, metric)) for metric in metrics]
        bands = [(metric, band) for metric, band in bands if len(band[0])]
        if bands and bands[0][0] == signal:
            return signal, bands
    return None


def group_figure(group: SeedGroup, size: Size = "single") -> Figure:
    """The group as a paper figure (see the module's docstring)."""
    width = FIGURE_WIDTHS[check_size(size)]
    timeline, names = group.timeline, group.action_names
    styles = dimension_styles(names)
    progress = _progress_bands(group)
    with paper_style():
        ratios = [2.4, 1.0] if progress is not None else [1.0]
        height = (3.0 if size == "single" else 2.8) * (1.0 if progress is not None else 0.72)
        figure = new_figure(width, height, len(ratios), ratios)
        weights_axes = figure.axes[0]
        shade_stages(weights_axes, group.stages, with_markers=True)
        _mark_seeds_showing(weights_axes, group.stages)
        weights_axes.axhline(1.0, color="#777777", linewidth=0.6, linestyle=(0, (1, 2)), zorder=1)
        for d, name in enumerate(names):
            style = styles[name]
            for weights in timeline.per_seed:
                weights_axes.plot(
                    timeline.steps,
                    weights[:, d],
                    color=style.color,
                    linewidth=0.4,
                    alpha=0.45,
                    zorder=2,
                )
            weights_axes.fill_between(
                timeline.steps,
                timeline.low[:, d],
                timeline.high[:, d],
                color=style.color,
                alpha=0.22,
                linewidth=0,
                zorder=2.5,
            )
            weights_axes.plot(
                timeline.steps,
                timeline.mean[:, d],
                color=style.color,
                linestyle=style.linestyle,
                label=name,
                zorder=3,
            )
        weights_axes.plot([], [], color="#777777", linewidth=0.4, label="each seed")
        recorded = "" if group.runs[0].weights_applied else ", recorded, not applied"
        weights_axes.set_ylabel(
            f"causal weight\n(mean of {len(group.series)} seeds{recorded};\n"
            f"band: {timeline.interval})"
        )
        top = float(np.nanmax(timeline.per_seed, initial=1.0))
        weights_axes.set_ylim(0, max(top, float(np.nanmax(timeline.high, initial=1.0))) * HEADROOM)
        legend_above(weights_axes, min(len(names) + 1, 2 if size == "single" else 5))
        if progress is not None:
            signal, bands = progress
            axes = figure.axes[1]
            shade_stages(axes, group.stages, with_markers=False)
            for (metric, (steps, mean, low, high)), linestyle in zip(
                bands, ("-", (0, (2, 1.5))), strict=False
            ):
                label = "training episodes" if metric == TRAINING_SUCCESS else "evaluations"
                axes.fill_between(steps, low, high, color="#222222", alpha=0.15, linewidth=0)
                axes.plot(steps, mean, color="#222222", linestyle=linestyle, label=label)
            axes.set_ylabel(signal_label(signal))
            if signal == SUCCESS_SIGNAL:
                axes.set_ylim(-0.05, 1.08)
                axes.set_yticks([0, 0.5, 1])
                axes.legend(loc="upper left", frameon=False, handlelength=1.8)
        step_axis(figure.axes[-1])
        limit_steps(figure, pd.Series(timeline.steps), group.stages)
        figure.align_ylabels(figure.axes)
    return figure


def _mark_seeds_showing(axes: Any, stages: list[GroupStage]) -> None:
    """Under each stage's symbol, in how many seeds the change that opens it appears."""
    from matplotlib.transforms import blended_transform_factory

    above = blended_transform_factory(axes.transData, axes.transAxes)
    for stage in stages:
        if stage.seeds_showing is None:
            continue
        axes.text(
            (stage.start_step + stage.end_step) / 2,
            MARKER_HEIGHT - 0.05,
            f"{stage.seeds_showing}/{stage.n_seeds}",
            transform=above,
            ha="center",
            va="top",
            fontsize=5.5,
            color="#333333",
            zorder=5,
        )


def export_group(
    run: Run | str | os.PathLike[str] | SeedGroup,
    fmt: str = "pdf",
    out: str | os.PathLike[str] | None = None,
    size: Size = "single",
) -> bytes | Path:
    """A group (``run``'s, `seed_group`, or one already built) as a figure (pdf, svg, png), a
    table (csv, json, parquet: `group_table`) or its stages in words (txt): bytes, or the path
    written."""
    fmt = check_format(fmt, GROUP_FORMATS, "a group")
    group = run if isinstance(run, SeedGroup) else seed_group(run)
    if len(group.runs) < MIN_GROUP_RUNS:
        # As the server lists no group of one seed: its "mean" and band would be that seed's.
        names = ", ".join(Path(one.path).name for one in group.runs) or "none"
        raise ValueError(
            f"a group needs {MIN_GROUP_RUNS} seeds or more with a causal interval, as the "
            f"dashboard's seeds card does; {group.task_id} {group.variant} has {names} here "
            "(export the run itself with --what timeline)"
        )
    if fmt in FIGURE_FORMATS:
        data = figure_bytes(group_figure(group, size), fmt)
    elif fmt == "txt":
        data = group_text(group).encode()
    else:
        stages = [stage.to_record() for stage in group.stages]
        data = encode_frame(group_table(group), fmt, {"group": group.summary()}, stages=stages)
    return deliver(data, out)


def write_group(run: Run, what: str, fmt: str, out: Any, options: ExportOptions) -> Any:
    """`formats.EXPORTS`' writer of the run's group (the runs of its task and variant in its
    folder, `seed_group`)."""
    return export_group(run, fmt, out, size=options.size)
