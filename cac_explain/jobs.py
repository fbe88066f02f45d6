"""One small background job queue: the server's renders and interventional checks both use it.

A `JobQueue` runs jobs one at a time on one daemon thread. The next job is the one with the
highest priority and, among equals, the one asked for most recently: a dashboard user dragging a
slider across ten checkpoints wants the one the slider stopped on first, not the first it
passed. Asking again for a queued job makes it the newest; asking again for a failed or
cancelled one runs it anew; a job can be cancelled (a running one stops at its next progress
report). With `preempt`, a running job that a newer request outranks is put back in the queue
at its next progress report and runs after it: the slider's stop does not wait for the render
of a checkpoint it only passed. Jobs never raise into the caller: a failure is
`state="failed"` with the error's text.
"""

from __future__ import annotations

import heapq
import itertools
import os
import threading
import time
import traceback
from collections.abc import Callable, Hashable
from dataclasses import dataclass, field
from typing import Any, Generic, Literal, TypeVar

Key = TypeVar("Key", bound=Hashable)
JobState = Literal["queued", "running", "done", "failed", "cancelled"]
FINISHED: tuple[JobState, ...] = ("done", "failed", "cancelled")


class Preempted(Exception):
    """Raised by `JobQueue.report` into a job's runner: stop. A preempted job is requeued; one
    stopped because the queue closes is cancelled."""


@dataclass
class Job(Generic[Key]):
    """A job's state as its runner and its watchers see it (read under the queue's lock)."""

    key: Key
    priority: int = 0
    state: JobState = "queued"
    progress: float = 0.0  # 0..1
    phase: str | None = None  # what the runner says it is doing ("recording", "rendering", ...)
    detail: str | None = None  # e.g. "3 of 25 episodes"
    result: Any = None
    error: str | None = None
    traceback: str | None = None
    submitted: float = field(default_factory=time.time)
    started: float | None = None
    finished: float | None = None
    sequence: int = 0  # larger: asked for more recently
    stop_asked: bool = False  # cancelled while running: it stops at its next progress report


class JobQueue(Generic[Key]):
    """`submit(key)` queues `run(job)` for `key` and returns its `Job` at once.

    `run` receives the job and reports through `report(job, ...)`; what it returns becomes
    `job.result`. `niceness` lowers the worker thread's priority on Linux, so the thread that
    answers requests stays responsive. `max_finished` finished jobs are kept, the oldest dropped.
    `preempt`: `report` raises `Preempted` in a running job that a queued one outranks (a higher
    priority, or the same and asked for later); the job goes back to the queue with its place,
    its progress starts again, and what the runner stored before (a cache) stays stored.
    `on_stop` runs in the worker thread as it stops (to free what belongs to that thread).
    """

    def __init__(
        self,
        name: str,
        run: Callable[[Job[Key]], Any],
        *,
        niceness: int = 0,
        max_finished: int = 512,
        preempt: bool = False,
        on_stop: Callable[[], None] | None = None,
    ) -> None:
        self._run = run
        self._on_stop = on_stop
        self._preempt = preempt
        self._niceness = niceness
        self._max_finished = max_finished
        self._jobs: dict[Key, Job[Key]] = {}
        self._heap: list[tuple[int, int, Key]] = []
        self._counter = itertools.count(1)
        self._condition = threading.Condition()
        self._closed = False
        self._thread = threading.Thread(target=self._serve, name=name, daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------------------ callers
    def submit(self, key: Key, *, priority: int = 0) -> Job[Key]:
        """The job for `key`: new, retried if it failed or was cancelled, moved to the front of
        its priority if still queued (and raised to `priority` if that is higher), else as is."""
        with self._condition:
            job = self._jobs.get(key)
            if job is not None and job.state in ("running", "done"):
                job.stop_asked = False  # asked for again before its cancel took effect
                return job
            if job is None or job.state in ("failed", "cancelled"):
                job = Job(key=key, priority=priority)
                self._jobs[key] = job
                self._forget_old()
            job.priority = max(job.priority, priority)
            job.sequence = next(self._counter)
            # Older heap entries of this key are skipped when popped (their sequence is stale).
            heapq.heappush(self._heap, (-job.priority, -job.sequence, key))
            self._condition.notify()
            return job

    def get(self, key: Key) -> Job[Key] | None:
        with self._condition:
            return self._jobs.get(key)

    def snapshot(self, key: Key) -> dict[str, Any] | None:
        """The job's fields, and `ahead`: how many queued jobs run before it (None unless it
        is queued); a consistent copy, safe to read while the job runs."""
        with self._condition:
            job = self._jobs.get(key)
            if job is None:
                return None
            fields = {name: getattr(job, name) for name in Job.__dataclass_fields__}
            fields["ahead"] = self._ahead(job) if job.state == "queued" else None
            return fields

    def cancel(self, key: Key) -> bool:
        """Cancel a queued job, or a running one at its next progress report (what its runner
        stored before stays stored); True if it was queued or running."""
        with self._condition:
            job = self._jobs.get(key)
            if job is None or job.state not in ("queued", "running"):
                return False
            if job.state == "running":
                job.stop_asked = True
            else:
                job.state, job.finished = "cancelled", time.time()
            return True

    def report(
        self,
        job: Job[Key],
        *,
        progress: float | None = None,
        phase: str | None = None,
        detail: str | None = None,
    ) -> None:
        """For runners: progress never goes back; phase and detail replace the old ones. A
        preemptible job that a queued one outranks gets `Preempted` here, and so does every job
        once the queue closes."""
        with self._condition:
            if self._closed and job.state == "running":
                raise Preempted(f"{job.key!r} stops: the queue is closing")
            if job.stop_asked and job.state == "running":
                raise Preempted(f"{job.key!r} stops: it was cancelled")
            if self._preempt and job.state == "running" and self._ahead(job):
                raise Preempted(f"{job.key!r} yields to a newer request")
            if progress is not None:
                job.progress = max(job.progress, min(1.0, float(progress)))
            if phase is not None:
                job.phase = phase
            if detail is not None:
                job.detail = detail

    def wait(self, key: Key, timeout: float | None = None) -> Job[Key]:
        """Block until the job has finished (for scripts and tests; the server polls)."""
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._condition:
            while True:
                job = self._jobs.get(key)
                if job is None:
                    raise KeyError(f"no job {key!r}")
                if job.state in FINISHED:
                    return job
                left = None if deadline is None else deadline - time.monotonic()
                if left is not None and left <= 0:
                    raise TimeoutError(f"job {key!r} still {job.state} after {timeout}s")
                self._condition.wait(left)

    def close(self, timeout: float = 10.0) -> None:
        """Cancel the queued jobs and the running one, which stops at its next progress report
        (what its runner stored before stays stored); wait up to `timeout` for it."""
        with self._condition:
            self._closed = True
            for job in self._jobs.values():
                if job.state == "queued":
                    job.state, job.finished = "cancelled", time.time()
            self._condition.notify_all()
        self._thread.join(timeout)

    # ------------------------------------------------------------------------------ the thread
    def _ahead(self, job: Job[Key]) -> int:
        mine = (-job.priority, -job.sequence)
        return sum(
            1
            for other in self._jobs.values()
            if other.state == "queued" and (-other.priority, -other.sequence) < mine
        )

    def _next(self) -> Job[Key] | None:
        """The queued job to run now (under the lock), or None when closed."""
        while not self._closed:
            while self._heap:
                _, negative_sequence, key = heapq.heappop(self._heap)
                job = self._jobs.get(key)
                if job is not None and job.state == "queued" and job.sequence == -negative_sequence:
                    return job
            self._condition.wait()
        return None

    def _serve(self) -> None:
        self._lower_priority()
        while True:
            with self._condition:
                job = self._next()
                if job is None:
                    break
                job.state, job.started = "running", time.time()
            try:
                result = self._run(job)
            except Preempted:
                with self._condition:
                    if self._closed or job.stop_asked:
                        job.state, job.finished = "cancelled", time.time()
                        job.stop_asked = False
                        self._condition.notify_all()
                    else:
                        job.state, job.started, job.progress, job.phase = "queued", None, 0.0, None
                        heapq.heappush(self._heap, (-job.priority, -job.sequence, job.key))
            except Exception as error:  # reported through the job, never raised
                with self._condition:
                    job.state, job.finished = "failed", time.time()
                    job.error = f"{type(error).__name__}: {error}"
                    job.traceback = traceback.format_exc()
                    self._condition.notify_all()
            else:
                with self._condition:
                    job.state, job.finished, job.progress = "done", time.time(), 1.0
                    job.result = result
                    self._condition.notify_all()
        if self._on_stop is not None:
            self._on_stop()

    def _forget_old(self) -> None:
        finished = sorted(
            (job for job in self._jobs.values() if job.state in FINISHED),
            key=lambda job: job.finished or 0.0,
        )
        excess = len(finished) - self._max_finished
        for job in finished[: max(0, excess)]:
            del self._jobs[job.key]

    def _lower_priority(self) -> None:
        # On Linux a thread is its own scheduling entity: this nices the worker thread (and the
        # threads it spawns, such as llvmpipe's), not the server.
        if self._niceness and hasattr(os, "setpriority"):
            try:
                os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), self._niceness)
            except OSError:
                pass
