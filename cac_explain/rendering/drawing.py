"""Drawing a recorded rollout's frames into JPEG files, a job that several processes can share.

A rollout's frames are independent of each other (each replays one recorded state), so they are
drawn in blocks of `BLOCK_FRAMES`, and whoever draws (the process that asked for the frames, and
the helper processes of `rendering.helper_pool`) takes the next block by creating its claim file in
the staging directory with `O_EXCL`: each block is drawn once, by whoever gets there first, and a
helper that starts late (spawning, building its task) simply takes fewer blocks. Mesa's llvmpipe
transforms vertices on one thread per context, so one process leaves most of a second core idle;
two processes draw a hammer-v3 rollout about 1.75x as fast.

Ending: the asking process drops a `CANCEL_FILE` when it has claimed the last block (or is
abandoning the render). A drawer checks it before each claim and again right after one, giving
the claim back if it is there, so after the cancel file exists no block is started; the asker
then waits only for blocks claimed before it (`unfinished_blocks`), never for a helper still
starting up. A frame's JPEG appears under its name only when complete (written, then renamed).
"""

from __future__ import annotations

import contextlib
import io
import os
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any

from cac_explain.rendering.errors import RenderingError
from cac_explain.runs.atomic import write_bytes

BLOCK_FRAMES = 10
CANCEL_FILE = ".cancel"
JPEG_QUALITY = 85

Draw = Callable[[], Any]
"""Draws the task's current state: a new (height, width, 3) uint8 array."""


def frame_name(index: int) -> str:
    return f"{index:06d}.jpg"


def claim_name(block: int) -> str:
    return f".claim-{block:05d}"


def n_blocks(n_frames: int) -> int:
    return -(-n_frames // BLOCK_FRAMES)


def cancel(directory: Path) -> None:
    """Tell every process drawing into `directory` to stop at its next block."""
    with contextlib.suppress(FileNotFoundError):
        (directory / CANCEL_FILE).touch()


def remove_markers(directory: Path, n_frames: int) -> None:
    """Drop the claim files (before the directory is renamed into place)."""
    for block in range(n_blocks(n_frames)):
        (directory / claim_name(block)).unlink(missing_ok=True)


def unfinished_blocks(directory: Path, n_frames: int) -> list[int]:
    """Blocks someone has claimed whose frames are not all there yet."""
    unfinished = []
    for block in range(n_blocks(n_frames)):
        if (directory / claim_name(block)).exists():
            frames = range(block * BLOCK_FRAMES, min((block + 1) * BLOCK_FRAMES, n_frames))
            if not all((directory / frame_name(index)).is_file() for index in frames):
                unfinished.append(block)
    return unfinished


def missing_frames(directory: Path, n_frames: int) -> list[int]:
    """Frames with no JPEG in `directory` (blocks a failed helper claimed but did not finish)."""
    return [index for index in range(n_frames) if not (directory / frame_name(index)).is_file()]


def draw_blocks(
    rollout: Any,
    task: Any,
    draw: Draw,
    directory: Path,
    *,
    progress: Callable[[float], None] | None = None,
) -> int:
    """Draw every unclaimed block of `rollout`'s frames into `directory`, claiming each first;
    returns the number of frames drawn here. `progress` gets the share of blocks claimed by
    anyone so far (all drawers claim in ascending order). Stops at a CANCEL_FILE (a block
    claimed as it appeared is given back); a directory that disappeared (the render was
    abandoned or finished) ends it with FileNotFoundError."""
    blocks = n_blocks(rollout.length)
    drawn = 0
    cancelled = directory / CANCEL_FILE
    with _JpegWriter() as writer:
        for block in range(blocks):
            if cancelled.exists():
                break
            if not _claim(directory, block):
                continue
            if cancelled.exists():
                (directory / claim_name(block)).unlink(missing_ok=True)
                break
            start = block * BLOCK_FRAMES
            for index in range(start, min(start + BLOCK_FRAMES, rollout.length)):
                writer.write(_draw_state(rollout, task, draw, index), directory / frame_name(index))
                drawn += 1
            if progress is not None:
                progress((block + 1) / blocks)
    return drawn


def draw_frames(
    rollout: Any, task: Any, draw: Draw, directory: Path, indices: Iterable[int]
) -> None:
    """Draw the given frames into `directory`, no claims: what a failed helper left undone."""
    with _JpegWriter() as writer:
        for index in indices:
            writer.write(_draw_state(rollout, task, draw, index), directory / frame_name(index))


@contextlib.contextmanager
def frame_source(
    task: Any, width: int, height: int, camera: str | None, mesh_cells: int | None
) -> Iterator[Draw]:
    """A function that draws the task's current state as a new (height, width, 3) uint8 array:
    the MuJoCo off-screen renderer, or for PyBullet (panda-gym) its CPU TinyRenderer from the
    suite's camera. Other tasks have no scene to draw: a RenderingError that says so."""
    if task.simulator == "mujoco":
        from cac_explain.rendering.offscreen import FrameRenderer

        with FrameRenderer(
            task.model,
            suite=task.suite,
            width=width,
            height=height,
            camera=camera,
            mesh_cells=mesh_cells,
        ) as renderer:
            yield lambda: renderer.render(task.data)
    elif task.simulator == "pybullet":
        if camera is not None:
            raise ValueError(
                f"{task.task_id} runs on PyBullet: its frames use panda-gym's camera only "
                f"(camera=None), not {camera!r}"
            )

        yield lambda: task.render_frame(width, height)
    else:
        raise RenderingError(
            f"{task.task_id} has no physics scene to draw (it does not run on MuJoCo or "
            "PyBullet): no frames"
        )


class KeptRenderers:
    """Tasks with their frame source, kept between renders by (task, size, camera, meshes), so
    that a render does not build them again: for hammer-v3 that is 0.7 s of a 3-4 s render (the
    task 0.15 s; the GL context and its meshes and textures 0.45 s). At most `keep` are kept,
    the oldest closed first. Use one from a single thread: a GL context belongs to the thread
    that made it, so `close` belongs there too."""

    def __init__(self, keep: int = 4) -> None:
        self.keep = keep
        self._kept: dict[tuple[Any, ...], tuple[Any, Draw, contextlib.ExitStack]] = {}

    def get(
        self, task_id: str, width: int, height: int, camera: str | None, mesh_cells: int | None
    ) -> tuple[Any, Draw]:
        """The task (reset it before use) and the function drawing its current state."""
        from cac_explain.envs import make

        key = (task_id, width, height, camera, mesh_cells)
        if key not in self._kept:
            while len(self._kept) >= self.keep:
                _, _, oldest = self._kept.pop(next(iter(self._kept)))
                oldest.close()
            with contextlib.ExitStack() as stack:
                task = make(task_id)
                stack.callback(task.close)
                draw = stack.enter_context(frame_source(task, width, height, camera, mesh_cells))
                self._kept[key] = (task, draw, stack.pop_all())
        task, draw, _ = self._kept[key]
        return task, draw

    def close(self) -> None:
        while self._kept:
            _, (_, _, stack) = self._kept.popitem()
            stack.close()


def write_jpeg(frame: Any, path: Path) -> None:
    """Encode and write a frame; the file appears under its name only when complete."""
    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(frame).save(buffer, format="JPEG", quality=JPEG_QUALITY)
    write_bytes(path, buffer.getvalue(), durable=False)  # a frame can be redrawn


def _claim(directory: Path, block: int) -> bool:
    try:
        os.close(os.open(directory / claim_name(block), os.O_CREAT | os.O_EXCL | os.O_WRONLY))
    except FileExistsError:
        return False
    return True


def _draw_state(rollout: Any, task: Any, draw: Draw, index: int) -> Any:
    task.set_physics_state(rollout.state(index))
    return draw()


class _JpegWriter:
    """Encodes and writes each frame on a second thread while the next one is drawn (Pillow
    releases the GIL while it encodes); one frame in flight, whose error surfaces on the next
    write or at exit."""

    def __init__(self) -> None:
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="cac-jpeg")
        self._writing: Future[None] | None = None

    def write(self, frame: Any, path: Path) -> None:
        if self._writing is not None:
            self._writing.result()
        self._writing = self._pool.submit(write_jpeg, frame, path)

    def __enter__(self) -> _JpegWriter:
        return self

    def __exit__(self, *_: object) -> None:
        try:
            if self._writing is not None:
                self._writing.result()
        finally:
            self._pool.shutdown(wait=True)
