"""The stages of a run shown with their policies: a figure (one column per stage, the last frame
of its checkpoint's rollout above the stage's mean weights) or a video (each stage's rollout with
its mean weights beside the frames)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cac_explain.explain.stages import format_step
from cac_explain.export.figures import FIGURE_WIDTHS, figure_bytes, paper_style
from cac_explain.export.formats import FIGURE_FORMATS, FILMSTRIP_FORMATS
from cac_explain.export.output import as_run, check_format, deliver
from cac_explain.export.style import dimension_styles
from cac_explain.export.video import (
    FPS,
    FRAME_SIZES,
    GIF_STRIDE,
    PANEL_WIDTHS,
    FrameComposer,
    Panel,
    encode_video,
    frame_footer,
    load_frame,
    rendered_frames,
)

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from cac_explain.explain import Stage
    from cac_explain.export.formats import ExportOptions
    from cac_explain.rendering import Rollout
    from cac_explain.runs import Run

FRAMES_PER_STAGE = 50
# The stage symbols of the figures (circle, triangle, star, ...) as text.
STAGE_SYMBOLS = ("●", "▲", "★", "◆", "■", "✚", "✖", "▼")


def _stage_rollouts(run: Run, size: str) -> list[tuple[Stage, int, Rollout, Path]]:
    """Per stage, the latest checkpoint at or before its end (`Run.checkpoint_for`) and that
    checkpoint's rendered rollout."""
    from cac_explain.explain import detect_stages
    from cac_explain.rendering import RolloutCache

    if not run.checkpoints:
        raise LookupError(f"{run.path} has no policy checkpoint to show the stages with")
    cache = RolloutCache(run.path)
    found = []
    for stage in detect_stages(run):
        checkpoint = run.checkpoint_for(stage.end_step)
        rollout, frames_dir = rendered_frames(cache, checkpoint, FRAME_SIZES[size])
        found.append((stage, checkpoint, rollout, frames_dir))
    return found


def _stage_title(index: int, stage: Stage) -> str:
    symbol = STAGE_SYMBOLS[index % len(STAGE_SYMBOLS)]
    return (
        f"{symbol} stage {index + 1}: {format_step(stage.start_step)}-{format_step(stage.end_step)}"
    )


def filmstrip_figure(run: Run | str | os.PathLike[str], size: str = "double") -> Figure:
    """One column per stage: the last frame of the rollout of the checkpoint for the stage's
    end, and the stage's mean weights beneath it."""
    run = as_run(run)
    stages = _stage_rollouts(run, size)
    names = run.action_names
    styles = dimension_styles(names)
    with paper_style():
        from matplotlib.figure import Figure

        columns = max(1, len(stages))
        width = FIGURE_WIDTHS[size]
        frame_height = width / columns * FRAME_SIZES[size][1] / FRAME_SIZES[size][0]
        bars_height = 0.16 * len(names) + 0.35
        figure = Figure(figsize=(width, frame_height + bars_height + 0.3), layout="constrained")
        grid = figure.add_gridspec(2, columns, height_ratios=[frame_height, bars_height])
        top = max((max(s.mean_weights.values()) for s, *_ in stages), default=1.0) * 1.1
        for index, (stage, checkpoint, rollout, frames_dir) in enumerate(stages):
            image_axes = figure.add_subplot(grid[0, index])
            image_axes.imshow(np.asarray(load_frame(frames_dir, rollout.length - 1)))
            image_axes.set_axis_off()
            image_axes.set_title(_stage_title(index, stage), fontsize=7, loc="left")
            bars = figure.add_subplot(grid[1, index])
            values = [stage.mean_weights[name] for name in names]
            bars.barh(range(len(names)), values, color=[styles[n].color for n in names], height=0.7)
            bars.axvline(1.0, color="#777777", linewidth=0.6, linestyle=(0, (1, 2)))
            bars.set_xlim(0, top)
            bars.invert_yaxis()
            bars.set_yticks(range(len(names)), names if index == 0 else [""] * len(names))
            bars.set_xlabel(f"mean weight (policy at {format_step(checkpoint)})", fontsize=6)
    return figure


def export_filmstrip(
    run: Run | str | os.PathLike[str],
    fmt: str = "png",
    out: str | os.PathLike[str] | None = None,
    *,
    size: str = "double",
) -> bytes | Path:
    """The stages shown with their rollouts: pdf / svg / png (``filmstrip_figure``), or mp4 /
    gif (per stage, up to ``FRAMES_PER_STAGE`` frames of its checkpoint's rollout with the
    stage's mean weights and span beside them)."""
    run = as_run(run)
    fmt = check_format(fmt, FILMSTRIP_FORMATS, "the stage filmstrip")
    if fmt in FIGURE_FORMATS:
        return deliver(figure_bytes(filmstrip_figure(run, size), fmt), out)
    composer = FrameComposer(run.action_names, FRAME_SIZES[size], PANEL_WIDTHS[size])
    images = []
    for index, (stage, checkpoint, rollout, frames_dir) in enumerate(_stage_rollouts(run, size)):
        panel = Panel(
            title=_stage_title(index, stage),
            subtitle=f"mean weights · policy at {format_step(checkpoint)} steps",
            weights=stage.mean_weights,
        )
        for i in stage_frame_indices(rollout.length):
            images.append(
                composer.compose(
                    load_frame(frames_dir, i), panel, rollout.actions[i], frame_footer(rollout, i)
                )
            )
    if not images:
        raise LookupError(f"{run.path} has no stages to show")
    return deliver(encode_video(images, fmt, FPS / GIF_STRIDE), out)


def stage_frame_indices(length: int) -> list[int]:
    """Up to FRAMES_PER_STAGE frames spread evenly over an episode, its last frame included."""
    count = min(length, FRAMES_PER_STAGE)
    return sorted({int(i) for i in np.rint(np.linspace(0, length - 1, count))})


def write_filmstrip(run: Run, what: str, fmt: str, out: Any, options: ExportOptions) -> Any:
    """`formats.EXPORTS`' writer of the stages as a filmstrip (figure or video)."""
    return export_filmstrip(run, fmt, out, size=options.size)
