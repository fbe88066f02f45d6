"""Interventional checks for the dashboard (``cac_explain.explain.intervention``): one background
thread runs them one at a time; results are kept in memory for the server's lifetime.

A check rolls out the checkpoint's policy ``episodes x (1 + action dims)`` times (tens of seconds
for a Meta-World checkpoint), far longer than a request should wait, so a request starts a job
and the page polls it.
"""

from __future__ import annotations

import queue
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

# Jobs kept before the oldest finished ones are dropped (each result is a few kB).
_MAX_JOBS = 256


@dataclass(frozen=True)
class CheckKey:
    run_path: Path
    step: int
    episodes: int
    noise_scale: float
    max_episode_steps: int | None
    seed: int


@dataclass
class CheckJob:
    key: CheckKey
    state: str = "queued"  # queued | running | done | failed
    error: str | None = None
    result: dict[str, Any] | None = None
    order: int = field(default=0)


class InterventionService:
    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._jobs: dict[CheckKey, CheckJob] = {}
        self._queue: queue.Queue[CheckJob | None] = queue.Queue()
        self._thread: threading.Thread | None = None
        self._submitted = 0

    def get(self, key: CheckKey) -> CheckJob | None:
        with self._lock:
            return self._jobs.get(key)

    def submit(self, key: CheckKey) -> CheckJob:
        """The job for ``key``, started if it is new or failed before (asking again retries)."""
        with self._lock:
            job = self._jobs.get(key)
            if job is not None and job.state != "failed":
                return job
            if self._thread is None:
                # A daemon: a check cannot be cancelled part-way, and a stopping server must not
                # wait minutes for one to finish.
                self._thread = threading.Thread(target=self._work, name="intervention", daemon=True)
                self._thread.start()
            self._submitted += 1
            job = CheckJob(key=key, order=self._submitted)
            self._jobs[key] = job
            self._forget_old()
            self._queue.put(job)
            return job

    def _forget_old(self) -> None:
        finished = sorted((j for j in self._jobs.values() if j.state in ("done", "failed")),
                          key=lambda j: j.order)  # fmt: skip
        while len(self._jobs) > _MAX_JOBS and finished:
            del self._jobs[finished.pop(0).key]

    def _work(self) -> None:
        while (job := self._queue.get()) is not None:
            self._run(job)

    def _run(self, job: CheckJob) -> None:
        from cac_explain.explain.intervention import intervention_check

        job.state = "running"
        key = job.key
        try:
            result = intervention_check(
                key.run_path,
                key.step,
                episodes=key.episodes,
                noise_scale=key.noise_scale,
                seed=key.seed,
                max_episode_steps=key.max_episode_steps,
            )
        except Exception as error:  # reported to the page; the server stays up
            job.error = f"{type(error).__name__}: {error}"
            job.state = "failed"
            return
        record = result.to_record()
        record.pop("run_path", None)  # the page knows the run by id, not by path
        job.result = record
        job.state = "done"

    def close(self) -> None:
        """Stop after the current check; queued ones are dropped."""
        with self._lock:
            while not self._queue.empty():
                self._queue.get_nowait()
            self._queue.put(None)
