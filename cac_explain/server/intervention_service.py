"""Interventional checks for the dashboard (``cac_explain.explain.intervention``), one at a time
on a `cac_explain.jobs.JobQueue`; each result is stored in its run's ``checks/``.

A check rolls out the checkpoint's policy ``episodes x (1 + action dims)`` times (tens of seconds
for a Meta-World checkpoint), far longer than a request should wait, so a request starts a job
and the page polls it. The check asked for last runs first. A check stored in the run
(`explain.stage_checks`, as `cac-explain stage-checks` leaves them) is answered as done at once.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cac_explain.jobs import Job, JobQueue

if TYPE_CHECKING:
    from cac_explain.explain.intervention import InterventionResult

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class CheckKey:
    run_path: Path
    step: int
    episodes: int
    noise_scale: float
    max_episode_steps: int | None
    seed: int

    def settings(self) -> dict[str, Any]:
        """The check's settings, as `intervention_check` and `stored_check` take them."""
        return {
            "episodes": self.episodes,
            "noise_scale": self.noise_scale,
            "seed": self.seed,
            "max_episode_steps": self.max_episode_steps,
        }


class InterventionService:
    def __init__(self) -> None:
        self._queue: JobQueue[CheckKey] = JobQueue("intervention", self._run)

    def get(self, key: CheckKey) -> dict[str, Any] | None:
        """The job's fields (state, progress, detail, error, result, ahead), None if never asked
        and not stored in the run."""
        return self._queue.snapshot(key) or _stored(key)

    def submit(self, key: CheckKey) -> dict[str, Any]:
        """The job for ``key``, started if it is new or failed before (asking again retries);
        a check stored in the run is not run again."""
        stored = _stored(key)
        if stored is not None:
            return stored
        self._queue.submit(key)
        found = self._queue.snapshot(key)
        assert found is not None
        return found

    def _run(self, job: Job[CheckKey]) -> InterventionResult:
        from cac_explain.explain.intervention import intervention_check
        from cac_explain.explain.stage_checks import save_check

        key = job.key

        def progress(done: int, total: int) -> None:
            self._queue.report(job, progress=done / total, detail=f"{done} of {total} rollouts")

        result = intervention_check(key.run_path, key.step, progress=progress, **key.settings())
        # Kept in the run as `cac-explain stage-checks` keeps its checks, so the page shows it
        # again after a restart; a run folder this server cannot write keeps it in memory only.
        try:
            save_check(key.run_path, result, key.max_episode_steps)
        except OSError as error:
            log.warning("the check of %s at step %d is not stored: %s", key.run_path, key.step,
                        error)  # fmt: skip
        return result

    def close(self) -> None:
        """Cancel the queued checks and the running one, which stops after its current rollout
        (its daemon thread does not hold a stopping server)."""
        self._queue.close(timeout=0.5)


def _stored(key: CheckKey) -> dict[str, Any] | None:
    from cac_explain.explain.stage_checks import stored_check

    result = stored_check(key.run_path, key.step, **key.settings())
    if result is None:
        return None
    return {"state": "done", "progress": 1.0, "detail": "stored in the run", "result": result}
