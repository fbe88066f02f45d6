"""The rollout cache inside a run: recorded rollouts, their JPEG frames and a thumbnail.

```
<run>/rollouts/policy-<step:09d>-ep<k>/
  rollout.safetensors, rollout.json        the recorded episode (see rollout.py)
  frames-<W>x<H>-<camera>/000000.jpg ...   one JPEG per frame, plus frames.json (written last)
  thumbnail.jpg                            the last frame, 160 px wide
```

Every piece is written into a temp directory next to its final name and renamed into place, so
a reader (the server, another process) sees nothing or the complete piece. Temp names start with
`.` and contain `.tmp-`, as in the run store. All paths are checked to stay inside the run.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import time
from collections.abc import Callable
from concurrent.futures import Future
from pathlib import Path
from typing import Any

from cac_explain.policy_replay import checkpoint_step_of
from cac_explain.rendering.drawing import (
    BLOCK_FRAMES,
    CANCEL_FILE,
    JPEG_QUALITY,
    KeptRenderers,
    cancel,
    draw_blocks,
    draw_frames,
    frame_name,
    missing_frames,
    remove_markers,
    unfinished_blocks,
)
from cac_explain.rendering.errors import (
    CorruptRolloutError,
    FrameIndexError,
    NotRenderedError,
    UnsafePathError,
)
from cac_explain.rendering.helper_pool import RenderHelpers, ShareRequest
from cac_explain.rendering.offscreen import (
    DEFAULT_HEIGHT,
    DEFAULT_MESH_CELLS,
    DEFAULT_WIDTH,
    camera_key,
)
from cac_explain.rendering.rollout import Rollout, read_info, record_rollout
from cac_explain.runs.atomic import discard_dir, replace_dir, replace_file, staging_dir
from cac_explain.runs.errors import NoCheckpointError
from cac_explain.runs.layout import FRAMES_INFO, ROLLOUTS_DIR

THUMBNAIL = "thumbnail.jpg"
THUMBNAIL_WIDTH = 160
# Helpers draw a block in well under a second; one that takes this long over it is stuck.
HELPER_TIMEOUT = 30.0

ProgressCallback = Callable[[float], None]
"""Called with the fraction done, 0..1, as frames are rendered."""


class RolloutCache:
    """Rollouts of one run's checkpoints, recorded and rendered on demand, kept in the run.

    Steps are checkpoint steps: a step without a checkpoint raises NoCheckpointError (a
    KeyError); `nearest_step` maps any step (a stage of the timeline) to its checkpoint.
    `mesh_cells` is the renderer's mesh simplification (`offscreen.simplify_meshes`; None draws
    the full meshes). `helpers` (`rendering.helper_pool.RenderHelpers`, shared between caches) draw
    a share of every render's frames in other processes; None draws them all here.
    `renderers` keeps each task's renderer between renders (`drawing.KeptRenderers`; only for a
    cache used from the thread that owns them); None builds them for each render.
    `frames_budget`: bytes of rendered frames the run may hold; after each render the oldest
    renders of other checkpoints are deleted (`evict_frames`) until the rest fit. None: no limit.
    """

    def __init__(
        self,
        run_path: str | os.PathLike[str],
        *,
        episode: int = 0,
        mesh_cells: int | None = DEFAULT_MESH_CELLS,
        helpers: RenderHelpers | None = None,
        renderers: KeptRenderers | None = None,
        frames_budget: int | None = None,
    ) -> None:
        from cac_explain.runs import open_run

        if episode < 0:
            raise ValueError(f"episode must be >= 0, got {episode}")
        if frames_budget is not None and frames_budget < 0:
            raise ValueError(f"the frames budget must be >= 0 bytes, got {frames_budget}")
        self.run = open_run(run_path)
        self.run_path = Path(self.run.path).resolve()
        self.episode = episode
        self.mesh_cells = mesh_cells
        self.helpers = helpers
        self.renderers = renderers
        self.frames_budget = frames_budget

    # ------------------------------------------------------------------------------ paths

    def nearest_step(self, step: int) -> int:
        """The checkpoint step nearest `step` (the earlier on a tie), re-reading the run so new
        checkpoints of a live run count."""
        self.run.refresh()
        nearest = self.run.nearest_checkpoint(step)
        if nearest is None:
            raise NoCheckpointError(self.run_path, step, [])
        return int(nearest[0])

    def rollout_dir(self, step: int) -> Path:
        """`<run>/rollouts/policy-<step>-ep<k>`, for a step that has a checkpoint."""
        step = self._checkpoint_step(step)
        return self._inside_run(
            self.run_path / ROLLOUTS_DIR / f"policy-{step:09d}-ep{self.episode}"
        )

    def frames_dir(
        self,
        step: int,
        width: int = DEFAULT_WIDTH,
        height: int = DEFAULT_HEIGHT,
        camera: str | None = None,
    ) -> Path:
        if width <= 0 or height <= 0:
            raise ValueError(f"frame size must be positive, got {width}x{height}")
        name = f"frames-{int(width)}x{int(height)}-{camera_key(camera)}"
        return self._inside_run(self.rollout_dir(step) / name)

    def thumbnail_path(self, step: int) -> Path:
        return self.rollout_dir(step) / THUMBNAIL

    # ---------------------------------------------------------------------------- rollouts

    def get(self, step: int) -> Rollout | None:
        """The cached rollout of `step`, or None when it was never recorded. A damaged one
        raises CorruptRolloutError (`record` replaces it)."""
        try:
            return Rollout.from_files(self.rollout_dir(step))
        except FileNotFoundError:
            return None

    def record(
        self,
        step: int,
        *,
        max_steps: int | None = None,
        progress: ProgressCallback | None = None,
    ) -> Rollout:
        """Record (or re-record) the rollout of `step` and store it; frames rendered from an
        earlier recording go with it. `max_steps` cuts the episode short (previews, tests)."""
        directory = self.rollout_dir(step)
        rollout = record_rollout(
            self.run_path, step, episode=self.episode, max_steps=max_steps, progress=progress
        )
        directory.parent.mkdir(parents=True, exist_ok=True)
        staging = staging_dir(directory)
        try:
            rollout.to_files(staging)
            replace_dir(staging, directory, keep_existing=False)
        finally:
            shutil.rmtree(staging, ignore_errors=True)
        return rollout

    def get_or_record(self, step: int, progress: ProgressCallback | None = None) -> Rollout:
        """The cached rollout of `step`, recorded first if it is not (`progress` gets the share
        of the episode recorded, 0..1)."""
        try:
            rollout = self.get(step)
        except CorruptRolloutError:
            rollout = None
        return rollout if rollout is not None else self.record(step, progress=progress)

    # ------------------------------------------------------------------------------ frames

    def render(
        self,
        step: int,
        width: int = DEFAULT_WIDTH,
        height: int = DEFAULT_HEIGHT,
        camera: str | None = None,
        progress: ProgressCallback | None = None,
    ) -> Path:
        """The directory of the rollout's JPEG frames at this size and camera, recording and
        rendering what is missing. Replays the recorded states; the policy is not re-run."""
        target = self.frames_dir(step, width, height, camera)
        if self._frames_info(target) is not None:
            if progress is not None:
                progress(1.0)
            return target
        rollout = self.get_or_record(step)
        staging = staging_dir(target)
        try:
            started = time.perf_counter()
            helper_frames = _render_jpegs(
                rollout,
                self.rollout_dir(step),
                staging,
                width,
                height,
                camera,
                self.mesh_cells,
                self.helpers,
                self.renderers,
                progress,
            )
            info = {
                "n_frames": rollout.length,
                "width": width,
                "height": height,
                "camera": camera,
                "mesh_cells": self.mesh_cells,
                "checkpoint_step": rollout.checkpoint_step,
                "episode": rollout.episode,
                "seconds": round(time.perf_counter() - started, 3),
                "frames_drawn_by_helpers": helper_frames,
                "mujoco_gl": os.environ.get("MUJOCO_GL"),
            }
            (staging / FRAMES_INFO).write_text(json.dumps(info, indent=1) + "\n")
            replace_dir(staging, target, keep_existing=True)
        finally:
            discard_dir(staging)
        if rollout.length and not self.thumbnail_path(step).exists():
            self._write_thumbnail(step, target / frame_name(rollout.length - 1))
        if self.frames_budget is not None:
            self.evict_frames(self.frames_budget, keep=target)
        return target

    def evict_frames(self, budget: int, keep: Path | None = None) -> list[Path]:
        """Delete the run's oldest rendered frames (by when they were rendered; the recorded
        rollouts and thumbnails stay, so a checkpoint renders again without re-running its
        policy) until the rest take at most ``budget`` bytes; ``keep`` is never deleted.
        Returns the frame folders deleted."""
        rendered = []
        for info in (self.run_path / ROLLOUTS_DIR).glob(f"policy-*/frames-*/{FRAMES_INFO}"):
            folder = info.parent
            size = sum(f.stat().st_size for f in folder.iterdir() if f.is_file())
            rendered.append((info.stat().st_mtime, str(folder), folder, size))
        total = sum(size for *_, size in rendered)
        deleted = []
        for *_, folder, size in sorted(rendered):
            if total <= budget:
                break
            if keep is not None and folder == Path(keep):
                continue
            discard_dir(self._inside_run(folder))
            total -= size
            deleted.append(folder)
        return deleted

    def frame_jpeg(
        self,
        step: int,
        index: int,
        width: int = DEFAULT_WIDTH,
        height: int = DEFAULT_HEIGHT,
        camera: str | None = None,
    ) -> bytes:
        """One rendered frame as JPEG bytes, read from the cache (NotRenderedError if the frames
        at this size and camera are not rendered yet; FrameIndexError outside the rollout)."""
        directory = self.frames_dir(step, width, height, camera)
        info = self._frames_info(directory)
        if info is None:
            raise NotRenderedError(
                f"frames {width}x{height} ({camera_key(camera)} camera) of step {step} are not "
                "rendered yet"
            )
        n_frames = int(info["n_frames"])
        if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < n_frames:
            raise FrameIndexError(f"frame {index!r} outside 0..{n_frames - 1} of step {step}")
        # The frame file itself, not only its folder: a symlinked frame must not leave the run.
        return self._inside_run(directory / frame_name(index)).read_bytes()

    def status(
        self,
        step: int,
        width: int = DEFAULT_WIDTH,
        height: int = DEFAULT_HEIGHT,
        camera: str | None = None,
    ) -> dict[str, Any]:
        """What is cached for `step`: recorded?, rendered (at this size and camera)?, n_frames,
        the rollout's summary and the sizes rendered so far. Reads JSON only."""
        directory = self.rollout_dir(step)
        try:
            summary: dict[str, Any] | None = read_info(directory)
        except (FileNotFoundError, CorruptRolloutError):
            summary = None
        frames = self._frames_info(self.frames_dir(step, width, height, camera))
        renders = []
        if directory.is_dir():
            for child in sorted(directory.glob("frames-*")):
                child_info = self._frames_info(child)
                if child_info is not None:
                    renders.append(
                        {k: child_info[k] for k in ("width", "height", "camera", "n_frames")}
                    )
        return {
            "step": self._checkpoint_step(step),
            "episode": self.episode,
            "recorded": summary is not None,
            "rendered": frames is not None,
            "n_frames": None if summary is None else int(summary["length"]),
            "width": width,
            "height": height,
            "camera": camera,
            "thumbnail": self.thumbnail_path(step).is_file(),
            "summary": summary,
            "renders": renders,
        }

    # ---------------------------------------------------------------------------- helpers

    def _checkpoint_step(self, step: int) -> int:
        try:
            return checkpoint_step_of(self.run, step)
        except NoCheckpointError:
            # A live run may have written it since we opened it.
            self.run.refresh()
            return checkpoint_step_of(self.run, step)

    def _inside_run(self, path: Path) -> Path:
        resolved = path.resolve()
        if not resolved.is_relative_to(self.run_path):
            raise UnsafePathError(f"{path} resolves to {resolved}, outside {self.run_path}")
        return resolved

    @staticmethod
    def _frames_info(directory: Path) -> dict[str, Any] | None:
        try:
            info = json.loads((directory / FRAMES_INFO).read_text())
        except (FileNotFoundError, NotADirectoryError, ValueError):
            return None
        return info if isinstance(info, dict) and isinstance(info.get("n_frames"), int) else None

    def _write_thumbnail(self, step: int, last_frame: Path) -> None:
        from PIL import Image

        with Image.open(last_frame) as frame:
            image = frame.convert("RGB")
        height = max(1, round(image.height * THUMBNAIL_WIDTH / image.width))
        image = image.resize((THUMBNAIL_WIDTH, height), Image.Resampling.LANCZOS)
        path = self.thumbnail_path(step)
        replace_file(
            path, lambda temp: image.save(temp, format="JPEG", quality=JPEG_QUALITY), durable=False
        )


def _render_jpegs(
    rollout: Rollout,
    rollout_dir: Path,
    directory: Path,
    width: int,
    height: int,
    camera: str | None,
    mesh_cells: int | None,
    helpers: RenderHelpers | None,
    renderers: KeptRenderers | None,
    progress: ProgressCallback | None,
) -> int:
    """Replay every recorded state into a task reset with the rollout's seed and write its JPEG,
    sharing the blocks of frames with `helpers` (`rendering.drawing`); returns how many frames
    the helpers drew. An exception here (a preempted job) stops the helpers before it leaves."""
    with contextlib.ExitStack() as stack:
        if renderers is None:
            renderers = stack.enter_context(contextlib.closing(KeptRenderers(keep=1)))
        task, draw = renderers.get(rollout.task_id, width, height, camera, mesh_cells)
        task.reset(seed=rollout.reset_seed)
        shares = []
        if helpers is not None and rollout.length > BLOCK_FRAMES:
            request = ShareRequest(rollout_dir, directory, width, height, camera, mesh_cells)
            shares = helpers.share(request)
        try:
            drawn_here = draw_blocks(rollout, task, draw, directory, progress=progress)
        finally:
            # Every block is claimed (or the render is abandoned): no drawer starts another,
            # and the blocks helpers claimed are waited for, a helper still starting is not.
            cancel(directory)
            _wait_for_claimed(directory, rollout.length, shares)
            if helpers is not None:
                helpers.settle(shares)
        missing = missing_frames(directory, rollout.length)
        draw_frames(rollout, task, draw, directory, missing)
    (directory / CANCEL_FILE).unlink(missing_ok=True)
    remove_markers(directory, rollout.length)
    if progress is not None:
        progress(1.0)
    return rollout.length - drawn_here - len(missing)


def _wait_for_claimed(directory: Path, n_frames: int, shares: list[Future[int]]) -> None:
    """Until every claimed block is drawn, every helper has ended, or HELPER_TIMEOUT passed
    (a block left unfinished is then drawn by the caller)."""
    deadline = time.monotonic() + HELPER_TIMEOUT
    while (
        shares
        and unfinished_blocks(directory, n_frames)
        and not all(share.done() for share in shares)
        and time.monotonic() < deadline
    ):
        time.sleep(0.005)
