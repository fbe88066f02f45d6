"""One background thread that records and renders rollouts for the server, one job at a time.

A single worker keeps rendering from starving the machine (Mesa's llvmpipe already spreads one
frame over the cores), and on Linux it lowers its own thread's priority so the server thread that
answers the page stays responsive. The GL context lives in that thread, as it must.
"""

from __future__ import annotations

import hashlib
import os
import queue
import threading
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from cac_explain.rendering.errors import UnknownJobError
from cac_explain.rendering.offscreen import DEFAULT_HEIGHT, DEFAULT_WIDTH

JobState = Literal["queued", "running", "done", "failed"]
WORKER_NICENESS = 10


@dataclass(frozen=True)
class RenderRequest:
    run_path: Path
    step: int
    episode: int
    width: int
    height: int
    camera: str | None

    @property
    def job_id(self) -> str:
        """Stable for the same request, so a repeated submit finds the same job."""
        fields = (self.run_path, self.step, self.episode, self.width, self.height, self.camera)
        text = "|".join(str(value) for value in fields)
        return hashlib.sha1(text.encode()).hexdigest()[:16]


@dataclass
class _Job:
    request: RenderRequest
    state: JobState = "queued"
    progress: float = 0.0
    error: str | None = None
    traceback: str | None = None
    frames_dir: Path | None = None
    submitted: float = field(default_factory=time.time)
    started: float | None = None
    finished: float | None = None

    def to_dict(self) -> dict[str, Any]:
        return {
            "id": self.request.job_id,
            "state": self.state,
            "progress": round(self.progress, 4),
            "error": self.error,
            "traceback": self.traceback,
            "run": str(self.request.run_path),
            "step": self.request.step,
            "episode": self.request.episode,
            "width": self.request.width,
            "height": self.request.height,
            "camera": self.request.camera,
            "frames_dir": None if self.frames_dir is None else str(self.frames_dir),
            "submitted": self.submitted,
            "started": self.started,
            "finished": self.finished,
        }


# Share of a job's progress bar given to recording the rollout (the rest is rendering); recording
# a 500-step Meta-World episode takes about a fifth of the time its frames take.
_RECORD_SHARE = 0.2


class RenderWorker:
    """`submit` queues a record-and-render job and returns its id at once; `job_status` reports
    it. Jobs never raise into the caller: a failure is `state="failed"` with the error text. The
    same request submitted again returns the same id (and retries it if it had failed)."""

    def __init__(self, *, niceness: int = WORKER_NICENESS) -> None:
        self._niceness = niceness
        self._jobs: dict[str, _Job] = {}
        self._lock = threading.Lock()
        self._queue: queue.Queue[str | None] = queue.Queue()
        self._thread = threading.Thread(target=self._serve, name="cac-render-worker", daemon=True)
        self._thread.start()

    def submit(
        self,
        run_path: str | os.PathLike[str],
        step: int,
        *,
        episode: int = 0,
        width: int = DEFAULT_WIDTH,
        height: int = DEFAULT_HEIGHT,
        camera: str | None = None,
    ) -> str:
        """Queue the rollout of checkpoint `step` for recording and rendering; returns the job
        id. Bad arguments (no such checkpoint, ...) surface as a failed job, not an exception."""
        request = RenderRequest(
            Path(run_path).resolve(), int(step), int(episode), int(width), int(height), camera
        )
        job_id = request.job_id
        with self._lock:
            job = self._jobs.get(job_id)
            if job is not None and job.state != "failed":
                return job_id
            self._jobs[job_id] = _Job(request)
        self._queue.put(job_id)
        return job_id

    def job_status(self, job_id: str) -> dict[str, Any]:
        """`{id, state: queued|running|done|failed, progress: 0..1, error, frames_dir, ...}`."""
        with self._lock:
            job = self._jobs.get(job_id)
            if job is None:
                raise UnknownJobError(f"no render job {job_id!r}")
            return job.to_dict()

    def find_job(
        self,
        run_path: str | os.PathLike[str],
        step: int,
        *,
        episode: int = 0,
        width: int = DEFAULT_WIDTH,
        height: int = DEFAULT_HEIGHT,
        camera: str | None = None,
    ) -> dict[str, Any] | None:
        """The status of the job for this request, or None if it was never submitted."""
        request = RenderRequest(Path(run_path).resolve(), step, episode, width, height, camera)
        try:
            return self.job_status(request.job_id)
        except UnknownJobError:
            return None

    def wait(self, job_id: str, timeout: float | None = None) -> dict[str, Any]:
        """Block until the job is done or failed (for scripts and tests; the server polls)."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            status = self.job_status(job_id)
            if status["state"] in ("done", "failed"):
                return status
            if deadline is not None and time.monotonic() > deadline:
                raise TimeoutError(f"render job {job_id} still {status['state']} after {timeout}s")
            time.sleep(0.02)

    def close(self, timeout: float = 10.0) -> None:
        """Stop after the job in progress; queued jobs are dropped."""
        self._queue.put(None)
        self._thread.join(timeout)

    def __enter__(self) -> RenderWorker:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()

    # ------------------------------------------------------------------------- the thread

    def _serve(self) -> None:
        self._lower_priority()
        while True:
            job_id = self._queue.get()
            if job_id is None:
                return
            with self._lock:
                job = self._jobs[job_id]
                job.state, job.started = "running", time.time()
            try:
                frames_dir = self._run(job)
            except Exception as error:  # reported through job_status, never raised
                with self._lock:
                    job.state, job.finished = "failed", time.time()
                    job.error = f"{type(error).__name__}: {error}"
                    job.traceback = traceback.format_exc()
            else:
                with self._lock:
                    job.state, job.finished, job.progress = "done", time.time(), 1.0
                    job.frames_dir = frames_dir

    def _run(self, job: _Job) -> Path:
        from cac_explain.rendering.cache import RolloutCache

        request = job.request
        cache = RolloutCache(request.run_path, episode=request.episode)
        rollout = cache.get_or_record(request.step)
        self._set_progress(job, _RECORD_SHARE if rollout.length else 0.0)
        return cache.render(
            request.step,
            request.width,
            request.height,
            request.camera,
            progress=lambda done: self._set_progress(
                job, _RECORD_SHARE + (1 - _RECORD_SHARE) * done
            ),
        )

    def _set_progress(self, job: _Job, value: float) -> None:
        with self._lock:
            job.progress = max(job.progress, min(1.0, value))

    def _lower_priority(self) -> None:
        # On Linux a thread is its own scheduling entity: this nices the worker thread (and the
        # llvmpipe threads it spawns), not the server.
        if self._niceness and hasattr(os, "setpriority"):
            try:
                os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), self._niceness)
            except OSError:
                pass
