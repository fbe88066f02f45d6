"""The background render worker: job lifecycle, idempotent submits, failures as job states."""

import time

import pytest
from rendering_runs import CHECKPOINT_STEPS, write_run

from cac_explain.rendering import RenderWorker, RolloutCache, UnknownJobError

STEP = CHECKPOINT_STEPS[1]


@pytest.fixture
def worker():
    with RenderWorker() as render_worker:
        yield render_worker


def test_job_goes_queued_running_done_without_blocking(tmp_path, worker):
    run = write_run(tmp_path / "run")
    RolloutCache(run).record(STEP, max_steps=12)  # keep the job short; the worker renders it
    job_id = worker.submit(run, STEP, width=48, height=32)
    # submit returns before the job has run: its first status is never "done".
    states, progress, phases = set(), [], set()
    deadline = time.monotonic() + 120
    while (status := worker.job_status(job_id))["state"] not in ("done", "failed"):
        states.add(status["state"])
        progress.append(status["progress"])
        phases.add(status["phase"])
        assert time.monotonic() < deadline, status
        time.sleep(0.005)
    assert status["state"] == "done", status["error"]
    assert states <= {"queued", "running"} and "running" in states
    assert phases <= {None, "recording", "rendering"} and "rendering" in phases
    assert progress == sorted(progress) and status["progress"] == 1.0
    assert status["frames_dir"] == str(RolloutCache(run).frames_dir(STEP, 48, 32))
    assert RolloutCache(run).status(STEP, 48, 32)["rendered"]
    assert worker.submit(run, STEP, width=48, height=32) == job_id  # idempotent
    assert worker.find_job(run, STEP, width=48, height=32)["state"] == "done"
    assert worker.find_job(run, STEP, width=64, height=32) is None


def test_failures_are_reported_not_raised(tmp_path, worker):
    run = write_run(tmp_path / "run")
    missing = worker.submit(run, 1234)
    not_a_run = worker.submit(tmp_path / "nowhere", STEP)
    bad_camera = worker.submit(run, STEP, camera="no-such-camera")
    for job_id, message in [
        (missing, "no checkpoint at step 1234"),
        (not_a_run, "nowhere"),
        (bad_camera, "no camera 'no-such-camera'"),
    ]:
        status = worker.wait(job_id, timeout=30)
        assert status["state"] == "failed" and message in status["error"]
    # the worker survives failures and a failed request can be retried
    assert worker.submit(run, 1234) == missing
    assert worker.wait(missing, timeout=30)["state"] == "failed"


def test_unknown_job_id_is_a_key_error(worker):
    with pytest.raises(UnknownJobError) as caught:
        worker.job_status("feedfacefeedface")
    assert isinstance(caught.value, KeyError) and "feedfacefeedface" in str(caught.value)


def test_the_newest_request_is_rendered_next(tmp_path, worker):
    """A slider dragged across checkpoints: after the job in progress, the last one asked for."""
    run = write_run(tmp_path / "run")
    RolloutCache(run).record(STEP, max_steps=12)
    # Five jobs of one recorded rollout (frame sizes differ), asked for one after another.
    ids = [worker.submit(run, STEP, width=40 + 8 * k, height=32) for k in range(5)]
    statuses = [worker.wait(job_id, timeout=120) for job_id in ids]
    assert all(status["state"] == "done" for status in statuses)
    first_started = min(range(len(ids)), key=lambda i: statuses[i]["started"])
    order = sorted(range(len(ids)), key=lambda i: statuses[i]["started"])
    # Whatever was running when the rest were queued, the others ran newest first.
    queued_after = [i for i in order if i != first_started]
    assert len(queued_after) == 4 and queued_after == sorted(queued_after, reverse=True)


def test_a_queued_job_is_dropped_on_request_and_asked_for_again_renders(tmp_path, worker):
    """The slider moved past a checkpoint whose render waits: that job goes, the one rendering
    finishes, and asking again brings the dropped one back (a running job's cancel:
    tests/test_jobs.py)."""
    run = write_run(tmp_path / "run")
    RolloutCache(run).record(STEP, max_steps=12)
    running = worker.submit(run, STEP, width=48, height=32)
    deadline = time.monotonic() + 120
    while worker.job_status(running)["state"] == "queued":
        assert time.monotonic() < deadline
        time.sleep(0.005)
    # Background work (priority < 0) never preempts the running job: it stays queued.
    waiting = worker.submit(run, STEP, width=56, height=32, priority=-1)
    assert worker.job_status(waiting)["state"] == "queued"
    assert worker.cancel(waiting)
    assert worker.job_status(waiting)["state"] == "cancelled"
    assert worker.wait(running, timeout=120)["state"] == "done"
    assert not worker.cancel(running) and not worker.cancel("feedfacefeedface")  # done; unknown
    assert not RolloutCache(run).status(STEP, 56, 32)["rendered"]
    assert worker.submit(run, STEP, width=56, height=32) == waiting
    assert worker.wait(waiting, timeout=120)["state"] == "done"
