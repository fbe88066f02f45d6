"""cac_explain.jobs.JobQueue: newest request first, priorities, retries, cancelling, progress."""

import threading
import time

import pytest

from cac_explain.jobs import JobQueue


@pytest.fixture
def blocked_queue():
    """A queue whose first job ("gate") holds the worker until the test opens the gate, so the
    order of the jobs queued behind it is the test's to check."""
    gate, started = threading.Event(), threading.Event()
    ran: list[str] = []

    def run(job):
        if job.key == "gate":
            started.set()
            gate.wait(10)
        if job.key.startswith("bad"):
            raise RuntimeError(f"{job.key} failed")
        queue.report(job, progress=0.5, phase="working", detail=f"half of {job.key}")
        ran.append(job.key)
        return job.key.upper()

    queue = JobQueue("test-jobs", run)
    queue.submit("gate")
    assert started.wait(10)
    yield queue, gate, ran
    gate.set()
    queue.close()


def test_the_newest_request_runs_first_within_a_priority(blocked_queue):
    queue, gate, ran = blocked_queue
    for key in ("a", "b", "c", "warm", "d"):
        queue.submit(key, priority=-1 if key == "warm" else 0)
    queue.submit("b")  # asked again: now the newest
    assert queue.snapshot("c")["ahead"] == 2  # b, then d
    assert queue.snapshot("warm")["ahead"] == 4  # background work waits for every request
    gate.set()
    queue.wait("warm", timeout=10)
    assert ran == ["gate", "b", "d", "c", "a", "warm"]
    done = queue.snapshot("a")
    assert done["state"] == "done" and done["result"] == "A" and done["progress"] == 1.0
    assert done["phase"] == "working" and done["detail"] == "half of a" and done["ahead"] is None


def test_a_failure_is_a_state_and_asking_again_retries(blocked_queue):
    queue, gate, _ = blocked_queue
    queue.submit("bad-1")
    gate.set()
    failed = queue.wait("bad-1", timeout=10)
    assert failed.state == "failed" and "RuntimeError: bad-1 failed" in failed.error
    assert "Traceback" in failed.traceback
    assert queue.submit("bad-1").state == "queued"  # a new attempt
    assert queue.wait("bad-1", timeout=10).state == "failed"
    assert queue.submit("gate").state == "done"  # a done job is not run again


def test_a_queued_job_can_be_cancelled_and_closing_cancels_the_rest(blocked_queue):
    queue, gate, ran = blocked_queue
    queue.submit("a")
    queue.submit("b")
    assert queue.cancel("a") and not queue.cancel("a") and not queue.cancel("nope")
    assert queue.snapshot("a")["state"] == "cancelled"
    assert queue.snapshot("b")["ahead"] == 0
    gate.set()
    queue.wait("b", timeout=10)
    assert ran == ["gate", "b"]
    queue.submit("late")
    queue.close()
    assert queue.snapshot("late")["state"] in ("cancelled", "done")


def test_waiting_has_a_timeout_and_an_unknown_key_is_a_key_error(blocked_queue):
    queue, _, _ = blocked_queue
    with pytest.raises(TimeoutError):
        queue.wait("gate", timeout=0.05)
    with pytest.raises(KeyError):
        queue.wait("never-submitted", timeout=1)
    assert queue.snapshot("never-submitted") is None


def test_a_newer_request_preempts_a_running_job_which_runs_after_it():
    """The slider passed "passed" and stopped on "stopped": "passed" yields at its next progress
    report, "stopped" runs, then "passed" again from the start; background work never preempts."""
    reporting, release = threading.Event(), threading.Event()
    attempts: list[str] = []

    def run(job):
        attempts.append(job.key)
        for step in range(100):
            queue.report(job, progress=step / 100)
            if job.key == "passed" and attempts.count("passed") == 1 and step == 10:
                reporting.set()
                release.wait(10)
        return job.key

    queue = JobQueue("test-preempt", run, preempt=True)
    try:
        queue.submit("passed")
        assert reporting.wait(10)
        queue.submit("warm", priority=-1)
        queue.submit("stopped")
        assert queue.snapshot("passed")["state"] == "running"
        release.set()
        assert queue.wait("warm", timeout=10).state == "done"
        assert attempts == ["passed", "stopped", "passed", "warm"]
        passed = queue.snapshot("passed")
        assert passed["state"] == "done" and passed["progress"] == 1.0
        assert queue.snapshot("stopped")["finished"] < passed["finished"]
    finally:
        queue.close()


def test_without_preempt_a_running_job_finishes_first(blocked_queue):
    queue, gate, ran = blocked_queue
    queue.submit("newer")
    gate.set()
    queue.wait("newer", timeout=10)
    assert ran == ["gate", "newer"]


def test_on_stop_runs_in_the_worker_thread_after_its_last_job():
    threads: dict[str, int] = {}

    def run(job):
        threads["job"] = threading.get_ident()

    queue = JobQueue(
        "test-jobs", run, on_stop=lambda: threads.setdefault("stop", threading.get_ident())
    )
    queue.wait(queue.submit("a").key, timeout=10)
    assert "stop" not in threads
    queue.close()
    assert threads["stop"] == threads["job"]


def test_closing_stops_the_running_job_at_its_next_report_and_cancels_it():
    """A server stopping mid-render: the running job ends at its next progress report, marked
    cancelled, and close returns at once instead of after the rest of the job."""
    reporting, release = threading.Event(), threading.Event()
    reports: list[int] = []

    def run(job):
        for step in range(1000):
            queue.report(job, progress=step / 1000)
            reports.append(step)
            if step == 10:
                reporting.set()
                release.wait(10)
        return job.key

    queue = JobQueue("test-close", run)
    queue.submit("long")
    queue.submit("queued")
    assert reporting.wait(10)
    closing = threading.Thread(target=queue.close, kwargs={"timeout": 10})
    closing.start()
    while not queue._closed:  # close has begun
        time.sleep(0.001)
    release.set()
    closing.join(10)
    assert not closing.is_alive()
    assert reports[-1] == 10  # no report past the one running when the queue closed
    assert queue.snapshot("long")["state"] == "cancelled"
    assert queue.snapshot("queued")["state"] == "cancelled"


def test_a_running_job_cancelled_stops_at_its_next_report_unless_asked_for_again():
    """A slider moved past the checkpoint being rendered: that render stops at its next
    progress report, cancelled, and the queue goes on; asked for again first, it runs on."""
    reporting, release = threading.Event(), threading.Event()
    reports: list[tuple[str, int]] = []

    def run(job):
        for step in range(20):
            queue.report(job, progress=step / 20)
            reports.append((job.key, step))
            if step == 5:
                reporting.set()
                release.wait(10)
        return job.key

    queue = JobQueue("test-cancel-running", run)
    queue.submit("passed")
    assert reporting.wait(10)
    assert queue.cancel("passed") and queue.snapshot("passed")["state"] == "running"
    release.set()
    assert queue.wait("passed", timeout=10).state == "cancelled"
    assert reports[-1] == ("passed", 5)  # no report past the one running when it was cancelled
    reporting.clear()
    release.clear()
    queue.submit("kept")  # a cancelled job asked for again runs anew; this one is kept
    assert reporting.wait(10)
    assert queue.cancel("kept")
    assert queue.submit("kept").state == "running"  # asked for again before its next report
    release.set()
    assert queue.wait("kept", timeout=10).state == "done"
    queue.close()
