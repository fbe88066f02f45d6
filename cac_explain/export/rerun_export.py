"""A run as a Rerun recording (``.rrd``, rerun-sdk 0.41): open it with ``rerun run.rrd``.

Everything from the run store lies on one ``train_step`` sequence timeline (environment steps):

- ``weights/<action>``: the causal weight of each action dimension, coloured as in the figures;
  where the run recorded bootstrap intervals, ``weights_lo/<action>`` and ``weights_hi/<action>``
  (and the same for the coefficients) are their ends, drawn fainter;
- ``action_coefficients/<action>``, ``observation_coefficients/<observation>``: the raw reward
  row of the adjacency;
- ``eval/success_rate``, ``eval/mean_return``, ``eval/reward_components/<name>``;
- ``train/<scalar>``: losses, alpha, entropy, throughput;
- ``stages``: one text entry per detected stage, at its first step, with its sentence;
- ``run``: a static text document saying which run this is.

A rollout, when asked for (`export_rollout_rrd`), lies on an ``env_step`` timeline.
"""

from __future__ import annotations

import os
import tempfile
import uuid
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from cac_explain.export.output import as_run, deliver, require_checkpoints, run_summary
from cac_explain.export.style import COMPONENT_COLORS, dimension_styles, hex_to_rgb

if TYPE_CHECKING:
    import rerun as rr

    from cac_explain.export.formats import ExportOptions
    from cac_explain.runs import Run

APPLICATION_ID = "cac-explain"
TRAIN_TIMELINE = "train_step"
ENV_TIMELINE = "env_step"
_NEUTRAL = "#222222"


def entity(*parts: str) -> str:
    """An entity path from parts that may hold spaces, slashes or brackets (dimension names)."""
    import rerun as rr

    return "/".join(rr.escape_entity_path_part(part) for part in parts)


def send_series(
    recording: rr.RecordingStream,
    path: str,
    timeline: str,
    steps: np.ndarray,
    values: np.ndarray,
    *,
    name: str,
    color: str,
) -> None:
    """One scalar series, sent as columns (one chunk, not one message per point)."""
    import rerun as rr

    known = np.isfinite(values)
    if not known.any():
        return
    recording.log(path, rr.SeriesLines(colors=[hex_to_rgb(color)], names=[name]), static=True)
    recording.send_columns(
        path,
        indexes=[rr.TimeColumn(timeline, sequence=steps[known].astype(np.int64))],
        columns=rr.Scalars.columns(scalars=values[known].astype(np.float64)),
    )


def _faded(color: str) -> str:
    """The colour halfway to white: an interval's ends beside its line."""
    red, green, blue = hex_to_rgb(color)
    return "#" + "".join(f"{(c + 255) // 2:02x}" for c in (red, green, blue))


def _numeric_columns(frame: pd.DataFrame, skip: Sequence[str] = ()) -> list[str]:
    return [
        c
        for c in frame.columns
        if c != "step"
        and c not in skip
        and pd.api.types.is_numeric_dtype(frame[c])
        and frame[c].dtype != bool
    ]


def log_run(recording: rr.RecordingStream, run: Run) -> None:
    """The run's timeline, metrics, training scalars and stages, on ``train_step``."""
    import rerun as rr

    from cac_explain.explain import detect_stages

    summary = run_summary(run)
    recording.log(
        "run",
        rr.TextDocument(
            "\n".join(f"- **{key}**: {value}" for key, value in summary.items()),
            media_type="text/markdown",
        ),
        static=True,
    )
    timeline = run.timeline
    steps = timeline["step"].to_numpy()
    styles = dimension_styles(run.action_names)
    for base, names in (
        ("weights", run.action_names),
        ("action_coefficients", run.action_names),
        ("observation_coefficients", run.observation_names),
    ):
        for field in (base, f"{base}_lo", f"{base}_hi"):
            for i, name in enumerate(names):
                column = f"{field}[{name}]"
                if column not in timeline:
                    continue
                color = styles[name].color if name in styles else COMPONENT_COLORS[i % 7]
                if field != base:
                    color = _faded(color)
                values = timeline[column].to_numpy(dtype=float)
                label = name if field == base else f"{name} ({field.rsplit('_', 1)[1]})"
                send_series(recording, entity(field, name), TRAIN_TIMELINE, steps, values,
                            name=label, color=color)  # fmt: skip

    for stream, frame in (("eval", run.metrics), ("train", run.train_scalars)):
        for i, column in enumerate(_numeric_columns(frame)):
            if column.startswith("reward_components["):
                path = entity(stream, "reward_components", column[len("reward_components[") : -1])
            else:
                path = entity(stream, column)
            values = pd.to_numeric(frame[column], errors="coerce").to_numpy(dtype=float)
            color = (
                _NEUTRAL if column in ("success_rate", "mean_return") else COMPONENT_COLORS[i % 7]
            )
            send_series(recording, path, TRAIN_TIMELINE, frame["step"].to_numpy(), values,
                        name=column, color=color)  # fmt: skip

    for stage in detect_stages(run):
        recording.set_time(TRAIN_TIMELINE, sequence=stage.start_step)
        recording.log("stages", rr.TextLog(stage.sentence, level="INFO"))
    recording.reset_time()


def new_recording(run: Run) -> rr.RecordingStream:
    """A recording whose id follows from the run's path, so re-exports of a run are one
    recording in the viewer rather than many."""
    import rerun as rr

    recording_id = uuid.uuid5(uuid.NAMESPACE_URL, f"cac-explain:{Path(run.path).resolve()}")
    return rr.RecordingStream(APPLICATION_ID, recording_id=recording_id, send_properties=False)


def save_recording(
    build: Callable[[rr.RecordingStream], None], run: Run, out: str | os.PathLike[str] | None
) -> bytes | Path:
    """Run ``build(recording)`` with the recording saving to a file, then hand the file over."""
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "recording.rrd"
        recording = new_recording(run)
        recording.save(path)
        try:
            build(recording)
            recording.flush()
        finally:
            recording.disconnect()
        return deliver(path.read_bytes(), out)


def export_rrd(
    run: Run | str | os.PathLike[str], out: str | os.PathLike[str] | None = None
) -> bytes | Path:
    """The run as a ``.rrd`` recording on the ``train_step`` timeline: bytes, or the path."""
    run = as_run(run)
    return save_recording(lambda recording: log_run(recording, run), run, out)


def export_rollout_rrd(
    run: Run, out: str | os.PathLike[str] | None, *, step: int | None, size: str = "single"
) -> bytes | Path:
    """The run's recording with one rollout added on ``env_step``: ``rollout/frame`` (JPEG),
    ``rollout/actions/<action>``, ``rollout/reward``, ``rollout/reward_components/<name>``,
    ``rollout/success``."""
    import rerun as rr

    from cac_explain.export.video import FRAME_SIZES, rendered_frames
    from cac_explain.rendering import RolloutCache

    cache = RolloutCache(run.path)
    checkpoint = cache.nearest_step(run.checkpoints[-1][0] if step is None else step)
    rollout, frames_dir = rendered_frames(cache, checkpoint, FRAME_SIZES[size])
    steps = np.arange(rollout.length, dtype=np.int64)

    def build(recording: rr.RecordingStream) -> None:
        from cac_explain.rendering.drawing import frame_name

        log_run(recording, run)
        recording.log(
            "rollout",
            rr.TextDocument(
                f"policy checkpoint at step {checkpoint}, episode {rollout.episode}, "
                f"return {rollout.episode_return:.2f}, success {rollout.succeeded}"
            ),
            static=True,
        )
        recording.send_columns(
            entity("rollout", "frame"),
            indexes=[rr.TimeColumn(ENV_TIMELINE, sequence=steps)],
            columns=rr.EncodedImage.columns(
                blob=[(frames_dir / frame_name(i)).read_bytes() for i in steps],
                media_type=["image/jpeg"] * rollout.length,
            ),
        )
        styles = dimension_styles(run.action_names)
        for i, name in enumerate(run.action_names):
            send_series(
                recording,
                entity("rollout", "actions", name),
                ENV_TIMELINE,
                steps,
                rollout.actions[:, i].astype(float),
                name=name,
                color=styles[name].color,
            )
        # (entity path, values, name, colour) of every further per-step series
        series = [(("reward",), rollout.rewards, "reward", "#222222")]
        for i, (name, values) in enumerate(sorted(rollout.reward_components.items())):
            color = COMPONENT_COLORS[i % len(COMPONENT_COLORS)]
            series.append((("reward_components", name), values, name, color))
        if rollout.success is not None:
            series.append((("success",), rollout.success, "success", "#222222"))
        for parts, values, name, color in series:
            send_series(
                recording,
                entity("rollout", *parts),
                ENV_TIMELINE,
                steps,
                np.asarray(values, dtype=float),
                name=name,
                color=color,
            )

    return save_recording(build, run, out)


def write_rrd(run: Run, what: str, fmt: str, out: Any, options: ExportOptions) -> Any:
    """`formats.EXPORTS`' writer of the run as a Rerun recording (timeline and curves alike)."""
    return export_rrd(run, out)


def write_rollout_rrd(run: Run, what: str, fmt: str, out: Any, options: ExportOptions) -> Any:
    """`formats.EXPORTS`' writer of the run plus a checkpoint's rollout as a Rerun recording."""
    require_checkpoints(run)
    return export_rollout_rrd(run, out, step=options.step, size=options.size)
