"""Rollouts with their causal weights as MP4 / GIF videos (the composer and the encoder), in the
spirit of the ACE authors' causal.gif. The per-stage filmstrip is `export/filmstrip.py`, a
rollout in a Rerun recording `export/rerun_export.py` (`export_rollout_rrd`).

Frames come from ``cac_explain.rendering.RolloutCache`` (recorded once per checkpoint, rendered
off-screen, cached inside the run). Beside each frame a panel shows the weights the checkpoint's
policy was trained under (the last causal step at or before the checkpoint), each dimension's
action at this step as a bar around zero, and the step's reward; colours are the figures' own.
Panels are drawn with Pillow, not matplotlib: a 500-frame episode composes in about a second.
"""

from __future__ import annotations

import io
import os
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cac_explain.explain.stages import format_step
from cac_explain.export.formats import VIDEO_FORMATS
from cac_explain.export.output import as_run, check_format, deliver, require_checkpoints
from cac_explain.export.style import dimension_styles, hex_to_rgb

if TYPE_CHECKING:
    from PIL import Image, ImageDraw, ImageFont

    from cac_explain.export.formats import ExportOptions
    from cac_explain.rendering import Rollout
    from cac_explain.runs import Run

FRAME_SIZES = {"single": (320, 240), "double": (480, 352)}
PANEL_WIDTHS = {"single": 256, "double": 352}
FPS = 25
# GIFs hold every second frame: half the size, and 12.5 fps still reads as motion.
GIF_STRIDE = 2
_BACKGROUND = (255, 255, 255)
_INK = (34, 34, 34)
_FAINT = (150, 150, 150)
_TRACK = (232, 232, 232)
# ffmpeg's H.264 encoder wants both sides divisible by 16 (macro blocks).
_MACRO_BLOCK = 16


@dataclass(frozen=True)
class Panel:
    """What is written beside a frame."""

    title: str
    subtitle: str
    weights: dict[str, float]


@cache
def _font(size: int) -> ImageFont.FreeTypeFont:
    """DejaVu Sans from matplotlib's own files: the figures' font, present offline."""
    import matplotlib as mpl
    from PIL import ImageFont

    path = Path(mpl.get_data_path()) / "fonts" / "ttf" / "DejaVuSans.ttf"
    return ImageFont.truetype(str(path), size)


def _round_up(value: int) -> int:
    return -(-value // _MACRO_BLOCK) * _MACRO_BLOCK


class FrameComposer:
    """Draws ``frame | panel`` images of a fixed size for one run's action dimensions."""

    def __init__(self, action_names: Sequence[str], frame_size: tuple[int, int], panel_width: int):
        self.names = list(action_names)
        self.styles = dimension_styles(self.names)
        self.frame_width, self.frame_height = frame_size
        self.panel_width = panel_width
        self.row_height = 30
        self.header = 40
        self.footer = 22
        needed = self.header + self.row_height * len(self.names) + self.footer
        self.width = _round_up(self.frame_width + panel_width)
        self.height = _round_up(max(self.frame_height, needed))

    def compose(
        self,
        frame: Image.Image,
        panel: Panel,
        action: np.ndarray | None = None,
        footer: str = "",
    ) -> Image.Image:
        from PIL import Image, ImageDraw

        canvas = Image.new("RGB", (self.width, self.height), _BACKGROUND)
        frame = frame.convert("RGB").resize((self.frame_width, self.frame_height))
        canvas.paste(frame, (0, (self.height - self.frame_height) // 2))
        draw = ImageDraw.Draw(canvas)
        left = self.frame_width + 12
        right = self.width - 12
        draw.text((left, 6), panel.title, font=_font(13), fill=_INK)
        draw.text((left, 23), panel.subtitle, font=_font(10), fill=_FAINT)
        scale = max(2.0, max(panel.weights.values(), default=1.0) * 1.05)
        for i, name in enumerate(self.names):
            top = self.header + i * self.row_height
            self._row(
                draw,
                name,
                panel.weights[name],
                None if action is None else action[i],
                top,
                left,
                right,
                scale,
            )
        if footer:
            draw.text((left, self.height - self.footer + 4), footer, font=_font(10), fill=_INK)
        return canvas

    def _row(
        self,
        draw: ImageDraw.ImageDraw,
        name: str,
        weight: float,
        action: float | None,
        top: int,
        left: int,
        right: int,
        scale: float,
    ) -> None:
        color = hex_to_rgb(self.styles[name].color)
        value = f"{weight:.2f}"
        value_width = int(draw.textlength("0.00", font=_font(10))) + 4
        draw.text((left, top), name, font=_font(10), fill=_INK)
        bar_top, bar_bottom = top + 14, top + 21
        bar_right = right - value_width
        draw.rectangle((left, bar_top, bar_right, bar_bottom), fill=_TRACK)
        length = (bar_right - left) * min(weight, scale) / scale
        draw.rectangle((left, bar_top, left + length, bar_bottom), fill=color)
        uniform = left + (bar_right - left) / scale  # where weight 1 (uniform) sits
        draw.line((uniform, bar_top - 2, uniform, bar_bottom + 2), fill=_INK, width=1)
        draw.text((bar_right + 4, bar_top - 3), value, font=_font(10), fill=_INK)
        if action is not None:
            # The action, in [-1, 1], as a thin bar from the track's middle.
            middle = (left + bar_right) / 2
            end = middle + (bar_right - left) / 2 * float(np.clip(action, -1.0, 1.0))
            draw.rectangle(
                (min(middle, end), bar_bottom + 2, max(middle, end), bar_bottom + 5), fill=_FAINT
            )


def weights_at(run: Run, step: int) -> dict[str, float]:
    """The weights in force at ``step``: the last causal step at or before it (uniform before
    the first one)."""
    timeline = run.timeline
    earlier = timeline[timeline["step"] <= step]
    if not len(earlier):
        return dict.fromkeys(run.action_names, 1.0)
    row = earlier.iloc[-1]
    return {name: float(row[f"weights[{name}]"]) for name in run.action_names}


def rendered_frames(cache: object, step: int, size: tuple[int, int]) -> tuple[Rollout, Path]:
    """The rollout of checkpoint `step` and the folder of its frames at `size`, recorded and
    rendered first where they are not cached."""
    rollout = cache.get_or_record(step)
    return rollout, cache.render(step, *size)


def load_frame(frames_dir: Path, index: int) -> Image.Image:
    from PIL import Image

    from cac_explain.rendering.drawing import frame_name

    with Image.open(frames_dir / frame_name(index)) as image:
        return image.convert("RGB")


def frame_footer(rollout: Rollout, index: int) -> str:
    text = f"t = {index + 1}/{rollout.length}   reward {rollout.rewards[index]:.2f}"
    if rollout.success is not None and rollout.success[: index + 1].any():
        text += "   success"
    return text


def _rollout_images(
    run: Run, step: int | None, size: str, stride: int
) -> tuple[list[Image.Image], Rollout]:
    from cac_explain.rendering import RolloutCache

    cache = RolloutCache(run.path)
    checkpoint = cache.nearest_step(run.checkpoints[-1][0] if step is None else step)
    rollout, frames_dir = rendered_frames(cache, checkpoint, FRAME_SIZES[size])
    composer = FrameComposer(run.action_names, FRAME_SIZES[size], PANEL_WIDTHS[size])
    panel = Panel(
        title="causal weights",
        subtitle=f"policy at {format_step(checkpoint)} steps · {run.task_id}",
        weights=weights_at(run, checkpoint),
    )
    images = [
        composer.compose(
            load_frame(frames_dir, i), panel, rollout.actions[i], frame_footer(rollout, i)
        )
        for i in range(0, rollout.length, stride)
    ]
    return images, rollout


def encode_video(images: Sequence[Image.Image], fmt: str, fps: float) -> bytes:
    """Frames as H.264 MP4 (yuv420p, plays everywhere) or a looping GIF."""
    if fmt == "gif":
        buffer = io.BytesIO()
        # Pillow merges identical neighbouring frames unless told not to; the frame count is
        # part of what a caller asked for.
        images[0].save(
            buffer,
            format="GIF",
            save_all=True,
            append_images=list(images[1:]),
            duration=round(1000 / fps),
            loop=0,
            optimize=False,
            disposal=1,
        )
        return buffer.getvalue()
    import imageio.v2 as imageio

    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "video.mp4"
        with imageio.get_writer(
            path,
            format="FFMPEG",
            fps=fps,
            codec="libx264",
            pixelformat="yuv420p",
            quality=8,
            macro_block_size=_MACRO_BLOCK,
            ffmpeg_log_level="error",
        ) as writer:
            for image in images:
                writer.append_data(np.asarray(image))
        return path.read_bytes()


def export_rollout(
    run: Run | str | os.PathLike[str],
    fmt: str = "mp4",
    out: str | os.PathLike[str] | None = None,
    *,
    step: int | None = None,
    size: str = "single",
) -> bytes | Path:
    """The rollout of the checkpoint nearest ``step`` (default: the last) as mp4 (every frame)
    or gif (every second frame), with the weights beside the frame. Records and renders what is
    not cached. (As a Rerun recording: ``rerun_export.export_rollout_rrd``.)"""
    run = as_run(run)
    fmt = check_format(fmt, VIDEO_FORMATS, "a rollout video")
    if not run.checkpoints:
        raise LookupError(f"{run.path} has no policy checkpoint to roll out")
    stride = GIF_STRIDE if fmt == "gif" else 1
    images, _ = _rollout_images(run, step, size, stride)
    return deliver(encode_video(images, fmt, FPS / stride), out)


def write_rollout(run: Run, what: str, fmt: str, out: Any, options: ExportOptions) -> Any:
    """`formats.EXPORTS`' writer of a checkpoint's rollout as a video."""
    require_checkpoints(run)
    return export_rollout(run, fmt, out, step=options.step, size=options.size)
