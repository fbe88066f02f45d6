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
    started = time.perf_counter()
    job_id = worker.submit(run, STEP, width=48, height=32)
    assert time.perf_counter() - started < 0.05
    states, progress = set(), []
    while (status := worker.job_status(job_id))["state"] not in ("done", "failed"):
        states.add(status["state"])
        progress.append(status["progress"])
        time.sleep(0.005)
    assert status["state"] == "done", status["error"]
    assert states <= {"queued", "running"} and "running" in states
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
