"""The pool of helper processes that draw a share of each rollout's frames beside the process that
asked.

Threads cannot do this: MuJoCo's GL context belongs to one thread and Python's GIL and Mesa
serialise two render threads in one process (tried: slower than one). Processes can: each helper
keeps its own task and off-screen renderer per (task, size, camera, meshes), built on its first
job and reused, and takes blocks of frames as `rendering.drawing` describes. Helpers start on the
first render (not with the server, so a server that never renders pays nothing), run at the
render worker's niceness, and a helper that dies only costs its unfinished blocks, which the
asking process draws itself. They are spawned, not forked, so a script that renders with helpers
needs the usual `if __name__ == "__main__":` guard.
"""

from __future__ import annotations

import atexit
import contextlib
import multiprocessing
import os
import threading
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path

from cac_explain.rendering.drawing import KeptRenderers, draw_blocks

# More helpers than this stop paying off: llvmpipe already rasterises on every core.
MAX_DEFAULT_HELPERS = 3


def default_helper_count() -> int:
    """One helper per core beyond the first, at most MAX_DEFAULT_HELPERS."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        cores = os.cpu_count() or 1
    return max(0, min(cores - 1, MAX_DEFAULT_HELPERS))


@dataclass(frozen=True)
class ShareRequest:
    """What a helper needs to draw blocks of one rollout: where the recorded rollout is, where
    the frames go, and how to draw them."""

    rollout_dir: Path
    frames_dir: Path
    width: int
    height: int
    camera: str | None
    mesh_cells: int | None


class RenderHelpers:
    """A pool of `processes` helper processes (default: `default_helper_count()`; 0 draws
    everything in the asking process). `share(request)` starts every helper on the request and
    returns their futures (each gives the frames that helper drew); `close()` stops them."""

    def __init__(self, processes: int | None = None, *, niceness: int = 0) -> None:
        count = default_helper_count() if processes is None else int(processes)
        if count < 0:
            raise ValueError(f"helper processes must be >= 0, got {processes}")
        self.processes = count
        self.niceness = niceness
        self._executor: ProcessPoolExecutor | None = None
        self._lock = threading.Lock()

    def share(self, request: ShareRequest) -> list[Future[int]]:
        if self.processes == 0:
            return []
        with self._lock:
            for _ in range(2):  # a pool broken by a helper that died is replaced once
                executor = self._pool()
                try:
                    return [executor.submit(_draw_share, request) for _ in range(self.processes)]
                except BrokenProcessPool:
                    self._discard()
            return []

    def settle(self, shares: list[Future[int]]) -> None:
        """Look at the shares that have finished: a pool whose helper died is replaced on the
        next `share`. Unfinished shares are left to end by themselves (they find the render's
        directory cancelled or gone)."""
        for future in shares:
            if future.done() and isinstance(future.exception(), BrokenProcessPool):
                with self._lock:
                    self._discard()
                return

    def close(self) -> None:
        """Stop the helpers now, without waiting for them: a render waits for its helpers'
        blocks before it ends, so what they still draw belongs to renders abandoned (a stopping
        server). A helper still starting up can take a minute on a busy machine (it runs niced),
        and a server that waited for it would not stop."""
        with self._lock:
            executor, self._executor = self._executor, None
        if executor is None:
            return
        # ProcessPoolExecutor.terminate_workers is Python 3.14's; before, its process table.
        terminate = getattr(executor, "terminate_workers", None)
        if terminate is not None:
            terminate()
            return
        processes = list((getattr(executor, "_processes", None) or {}).values())
        executor.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            process.terminate()
        for process in processes:
            process.join(timeout=2)
            if process.is_alive():  # SIGTERM ignored (inherited as ignored) or not yet delivered
                process.kill()
                process.join(timeout=5)

    def __enter__(self) -> RenderHelpers:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()

    def _pool(self) -> ProcessPoolExecutor:
        if self._executor is None:
            # spawn, not fork: the asking process holds GL contexts and threads that a fork
            # would copy half-made.
            self._executor = ProcessPoolExecutor(
                self.processes,
                mp_context=multiprocessing.get_context("spawn"),
                initializer=_start_helper,
                initargs=(self.niceness,),
            )
        return self._executor

    def _discard(self) -> None:
        executor, self._executor = self._executor, None
        if executor is not None:
            executor.shutdown(wait=False, cancel_futures=True)


# --------------------------------------------------------------------- inside a helper process

_renderers: KeptRenderers | None = None


def _start_helper(niceness: int) -> None:
    if niceness:
        with contextlib.suppress(OSError):
            os.nice(niceness)
    from cac_explain.rendering.offscreen import use_offscreen_gl

    use_offscreen_gl()


def _close_renderers() -> None:
    # Explicitly, before interpreter teardown: EGL contexts left to the garbage collector are
    # released after EGL itself and print errors. Registered after the first renderer exists,
    # so that it runs before the EGL display's own exit handler (atexit runs last-in first-out).
    if _renderers is not None:
        _renderers.close()


def _draw_share(request: ShareRequest) -> int:
    global _renderers
    from cac_explain.rendering.rollout import Rollout

    rollout = Rollout.from_files(request.rollout_dir)
    first = _renderers is None
    if _renderers is None:
        _renderers = KeptRenderers()
    task, draw = _renderers.get(
        rollout.task_id, request.width, request.height, request.camera, request.mesh_cells
    )
    if first:
        atexit.register(_close_renderers)
    task.reset(seed=rollout.reset_seed)
    try:
        return draw_blocks(rollout, task, draw, request.frames_dir)
    except FileNotFoundError:  # the asking process abandoned the render
        return 0
