"""The scene panel's link to ``cac_explain.rendering``: rollout caches and one render worker.

Loaded on first use: importing MuJoCo and picking a GL backend costs time at start, and a server
whose runs have no checkpoints never needs them. Without the rendering package (or its GL
libraries) the panel says why instead of failing. `warm` renders a few checkpoints of untouched
runs in the background when the server starts.
"""

from __future__ import annotations

import threading
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from cac_explain.rendering import RolloutCache
    from cac_explain.rendering.scene import SceneServer
    from cac_explain.rendering.worker import RenderWorker
    from cac_explain.server.registry import ServedRun
from cac_explain.server.snapshot import Snapshot

# Renders queued when the server starts on runs nobody has looked at: below every request (the
# render worker runs requests first) and few, so a laptop is not kept busy for long.
WARMING_PRIORITY = -1
WARMING_CHECKPOINTS_PER_RUN = 4


class RenderingUnavailable(Exception):
    """The rendering package cannot be used here; the message says why."""


class SceneService:
    """Rollout caches per run, one render worker, and the Viser scene (all made on first use).
    `frames_budget`: bytes of rendered frames each run may hold (`RolloutCache`)."""

    def __init__(self, render_helpers: int | None = None, frames_budget: int | None = None) -> None:
        self.render_helpers = render_helpers
        self.frames_budget = frames_budget
        self._lock = threading.Lock()
        self._caches: dict[Path, tuple[RolloutCache, threading.Lock]] = {}
        self._worker: RenderWorker | None = None
        self._viser: SceneServer | None = None
        self._viser_lock = threading.Lock()
        self._unavailable: str | None = None
        self._scene_reasons: dict[str, str | None] = {}

    def _load(self) -> None:
        if self._unavailable is not None:
            raise RenderingUnavailable(self._unavailable)
        try:
            import cac_explain.rendering  # noqa: F401  (picks the off-screen GL backend)
            from cac_explain.rendering.worker import RenderWorker
        except ImportError as error:  # OSError too: a GL library that will not load
            self._unavailable = f"scene rendering is not available here: {error}"
            raise RenderingUnavailable(self._unavailable) from error
        if self._worker is None:
            self._worker = RenderWorker(
                helpers=self.render_helpers, frames_budget=self.frames_budget
            )

    def worker(self) -> RenderWorker:
        with self._lock:
            self._load()
            assert self._worker is not None
            return self._worker

    @contextmanager
    def cache(self, run_path: Path) -> Iterator[RolloutCache]:
        """The run's rollout cache, one caller at a time (it refreshes its own Run reader)."""
        with self._lock:
            self._load()
            if run_path not in self._caches:
                from cac_explain.rendering import RolloutCache

                self._caches[run_path] = (RolloutCache(run_path), threading.Lock())
            cache, lock = self._caches[run_path]
        with lock:
            yield cache

    def why_no_scene(self, task_id: str) -> str | None:
        """Why runs of `task_id` have no scene here (None: they have one), said up front so the
        panel does not queue a render per checkpoint that can only fail. Decided once per task
        by building it: the same check the recorder would make, first."""
        with self._lock:
            if task_id not in self._scene_reasons:
                # The rendering package first: it picks the off-screen GL backend, which must
                # happen before MuJoCo is imported (building the task imports it).
                try:
                    self._load()
                except RenderingUnavailable as error:
                    return str(error)
                self._scene_reasons[task_id] = _scene_reason(task_id)
            return self._scene_reasons[task_id]

    @property
    def viser_port(self) -> int | None:
        """The port on 127.0.0.1 of the Viser server (reached through `routers.viser`); None
        before the first 3D request starts it."""
        with self._viser_lock:
            return None if self._viser is None else self._viser.port

    def show_in_viser(self, run_path: Path, step: int, frame: int) -> int:
        """Pose the shared Viser scene as frame ``frame`` of checkpoint ``step``'s rollout;
        returns the frame shown. One scene for every page: the newest call wins."""
        with self._lock:
            self._load()
        with self._viser_lock:
            if self._viser is None:
                from cac_explain.rendering.scene import SceneServer

                self._viser = SceneServer("127.0.0.1")
            shown = self._viser.shown
            if shown is None or (shown["run"], shown["step"]) != (str(run_path), step):
                self._viser.show(run_path, step, frame=frame)
            else:
                self._viser.set_frame(frame)
            return int(self._viser.frame or 0)

    def warm(self, runs: Iterable[ServedRun]) -> int:
        """Queue background renders of a few checkpoints (`warming_steps`) of every run with a
        scene and nothing rendered yet, below every request's priority, so that a newcomer's
        first scrub finds frames. Returns the number of jobs queued."""
        queued = 0
        # Among equal priorities the newest submission runs first: the runs and their
        # checkpoints are submitted last to first, so the first run the page opens goes first.
        for entry in reversed(list(runs)):
            steps = warming_steps(entry.snapshot)
            if not steps or not _is_listed(entry.run.task_id):
                continue
            if self.why_no_scene(entry.run.task_id) is not None:
                continue
            try:
                with self.cache(entry.path) as cache:
                    checkpoints = entry.snapshot.checkpoint_steps
                    if any(cache.status(step)["recorded"] for step in checkpoints):
                        continue  # already looked at: its owner knows what to render
                worker = self.worker()
            except RenderingUnavailable:
                return queued
            for step in reversed(steps):
                worker.submit(entry.path, step, priority=WARMING_PRIORITY)
            queued += len(steps)
        return queued

    def close(self) -> None:
        if self._worker is not None:
            self._worker.close(timeout=2.0)
        if self._viser is not None:
            self._viser.close()


def warming_steps(snapshot: Snapshot, limit: int = WARMING_CHECKPOINTS_PER_RUN) -> list[int]:
    """The checkpoints worth rendering before anyone asks, first first: the one at (or just
    before) the start of each detected stage after the first, where the weights changed, then
    the last one, then the first; at most `limit`."""
    steps = [snapshot.checkpoint_for(stage.start_step) for stage in snapshot.stages[1:]]
    if snapshot.checkpoint_steps:
        steps += [snapshot.checkpoint_steps[-1], snapshot.checkpoint_steps[0]]
    return list(dict.fromkeys(step for step in steps if step is not None))[:limit]


def _is_listed(task_id: str) -> bool:
    from cac_explain.envs import UnknownTaskError, task_spec

    try:
        task_spec(task_id)
    except UnknownTaskError:
        return False
    return True


def _scene_reason(task_id: str) -> str | None:
    from cac_explain.envs import UnknownTaskError, make

    try:
        task = make(task_id)
    except UnknownTaskError:
        return None  # said by the scene routes as a 409 naming the task
    except ImportError as error:  # a suite's extra that this install lacks
        return f"{task_id} cannot be built here: {error}"
    try:
        if task.simulator is None:
            return (
                f"{task_id} runs on no physics simulator (no MuJoCo or PyBullet state), so its "
                "policy has no scene to replay; its weights and curves are all there is"
            )
        return None
    finally:
        task.close()
