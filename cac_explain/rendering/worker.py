"""The server's renders: record and render rollouts in the background, one job at a time.

One worker thread (`cac_explain.jobs.JobQueue`) keeps rendering from starving the machine (Mesa's
llvmpipe already spreads one frame over the cores); it runs at a lower priority so the thread
that answers the page stays responsive, and the GL context lives in it, as it must. The newest
request goes first: a slider dragged across ten checkpoints renders the one it stopped on next,
pausing the render of one it passed (which runs again later, its recorded rollout kept), and
warming jobs (priority < 0) wait until nobody is asking for anything. Each render shares its
frames with helper processes (`rendering.helper_pool`), one per core beyond the first by default.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cac_explain.jobs import Job, JobQueue
from cac_explain.rendering.drawing import KeptRenderers
from cac_explain.rendering.errors import UnknownJobError
from cac_explain.rendering.helper_pool import RenderHelpers
from cac_explain.rendering.offscreen import DEFAULT_HEIGHT, DEFAULT_WIDTH

WORKER_NICENESS = 10
# Share of a job's progress bar given to recording the rollout (the rest is rendering); recording
# a Meta-World episode takes about a fifth of the time its frames take.
_RECORD_SHARE = 0.2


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


class RenderWorker:
    """`submit` queues a record-and-render job and returns its id at once; `job_status` reports
    it. Jobs never raise into the caller: a failure is `state="failed"` with the error text. The
    same request submitted again returns the same id: a queued one moves to the front, a failed
    one is retried. `helpers`: helper processes drawing a share of each render's frames
    (default: one per core beyond the first; 0: none). `frames_budget`: bytes of rendered frames
    each run may hold, the oldest renders evicted past it (`RolloutCache`; None: no limit)."""

    def __init__(
        self,
        *,
        niceness: int = WORKER_NICENESS,
        helpers: int | None = None,
        frames_budget: int | None = None,
    ) -> None:
        self._frames_budget = frames_budget
        self._helpers = RenderHelpers(helpers, niceness=niceness)
        # Used by the queue's thread only, which owns their GL contexts and closes them.
        self._renderers = KeptRenderers()
        self._queue: JobQueue[RenderRequest] = JobQueue(
            "cac-render-worker",
            self._run,
            niceness=niceness,
            preempt=True,
            on_stop=self._renderers.close,
        )
        self._requests: dict[str, RenderRequest] = {}

    def submit(
        self,
        run_path: str | os.PathLike[str],
        step: int,
        *,
        episode: int = 0,
        width: int = DEFAULT_WIDTH,
        height: int = DEFAULT_HEIGHT,
        camera: str | None = None,
        priority: int = 0,
    ) -> str:
        """Queue the rollout of checkpoint `step` for recording and rendering; returns the job
        id. Bad arguments (no such checkpoint, ...) surface as a failed job, not an exception.
        `priority` < 0 is background work (warming the cache) that waits for every request."""
        request = RenderRequest(
            Path(run_path).resolve(), int(step), int(episode), int(width), int(height), camera
        )
        self._requests[request.job_id] = request
        self._queue.submit(request, priority=priority)
        return request.job_id

    def job_status(self, job_id: str) -> dict[str, Any]:
        """`{id, state: queued|running|done|failed|cancelled, progress: 0..1, phase:
        recording|rendering, ahead: queued jobs before it, error, frames_dir, ...}`."""
        request = self._requests.get(job_id)
        fields = None if request is None else self._queue.snapshot(request)
        if fields is None:
            raise UnknownJobError(f"no render job {job_id!r}")
        return {
            "id": job_id,
            "state": fields["state"],
            "progress": round(fields["progress"], 4),
            "phase": fields["phase"],
            "ahead": fields["ahead"],
            "error": fields["error"],
            "traceback": fields["traceback"],
            "run": str(request.run_path),
            "step": request.step,
            "episode": request.episode,
            "width": request.width,
            "height": request.height,
            "camera": request.camera,
            "frames_dir": None if fields["result"] is None else str(fields["result"]),
            "submitted": fields["submitted"],
            "started": fields["started"],
            "finished": fields["finished"],
        }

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

    def cancel(self, job_id: str) -> bool:
        """Drop a job (a slider moved past its checkpoint): a queued one at once, a running one
        at its next block of frames (its recorded rollout kept). True if it was queued or
        running."""
        request = self._requests.get(job_id)
        return request is not None and self._queue.cancel(request)

    def wait(self, job_id: str, timeout: float | None = None) -> dict[str, Any]:
        """Block until the job has finished (for scripts and tests; the server polls)."""
        request = self._requests.get(job_id)
        if request is None:
            raise UnknownJobError(f"no render job {job_id!r}")
        self._queue.wait(request, timeout)
        return self.job_status(job_id)

    def close(self, timeout: float = 10.0) -> None:
        """Cancel the queued jobs and the running one (it stops at its next block of frames,
        its recorded rollout kept); the helpers stop."""
        self._queue.close(timeout)
        self._helpers.close()

    def __enter__(self) -> RenderWorker:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()

    # ------------------------------------------------------------------------- the thread
    def _run(self, job: Job[RenderRequest]) -> Path:
        from cac_explain.rendering.cache import RolloutCache

        request = job.key
        cache = RolloutCache(
            request.run_path,
            episode=request.episode,
            helpers=self._helpers,
            renderers=self._renderers,
            frames_budget=self._frames_budget,
        )
        self._queue.report(job, phase="recording")
        cache.get_or_record(
            request.step,
            progress=lambda done: self._queue.report(job, progress=_RECORD_SHARE * done),
        )
        self._queue.report(job, progress=_RECORD_SHARE, phase="rendering")
        return cache.render(
            request.step,
            request.width,
            request.height,
            request.camera,
            progress=lambda done: self._queue.report(
                job, progress=_RECORD_SHARE + (1 - _RECORD_SHARE) * done
            ),
        )
