"""Live updates: records appended to a served run reach an SSE client and the API at once."""

from __future__ import annotations

import json
import queue
import threading
import time
import urllib.request

import pytest
from support.runs import create_run

from cac_explain import open_run
from cac_explain.runs import RunWriter


class EventStream:
    """Reads /api/events in a thread; ``next(kind)`` waits for the next event of that kind."""

    def __init__(self, url: str) -> None:
        self.events: queue.Queue[tuple[str, dict]] = queue.Queue()
        self.reply = urllib.request.urlopen(url + "/api/events", timeout=30)
        assert self.reply.headers["content-type"].startswith("text/event-stream")
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self) -> None:
        kind, data = "message", ""
        for raw in self.reply:
            line = raw.decode().rstrip("\n")
            if line.startswith("event: "):
                kind = line[len("event: ") :]
            elif line.startswith("data: "):
                data += line[len("data: ") :]
            elif not line and data:
                self.events.put((kind, json.loads(data)))
                kind, data = "message", ""

    def next(self, kind: str, until=lambda event: True, timeout: float = 15.0) -> dict:
        deadline = time.monotonic() + timeout
        while (left := deadline - time.monotonic()) > 0:
            try:
                got_kind, event = self.events.get(timeout=left)
            except queue.Empty:
                break
            if got_kind == kind and until(event):
                return event
        pytest.fail(f"no {kind!r} event in {timeout} s")

    def close(self) -> None:
        """After the server stopped: the stream has ended, so the reader is done with it."""
        self.reader.join(timeout=5)
        self.reply.close()


def _timeline_record(run, step: int) -> dict:
    previous = run.records("timeline")[-1]
    return {**previous, "step": step, "weights": [1.4, 0.8, 0.9, 0.9]}


def test_appended_intervals_evaluations_checkpoints_and_runs_arrive_live(
    growing_folder, start_server
):
    run_dir = growing_folder / "reach-cac"
    server = start_server(growing_folder)
    stream = EventStream(server.url)
    writer = None
    try:
        stream.next("runs")  # sent on connect, so a reconnected page catches up
        run = open_run(run_dir)
        writer, state = RunWriter.resume(run_dir)
        assert state is not None and state.step == 400

        writer.append_timeline(_timeline_record(run, 500))
        event = stream.next("run", until=lambda e: e["run"]["intervals"] == 5)
        assert event["run"]["id"] == "reach-cac" and event["run"]["last_step"] == 500
        timeline = server.get("/api/runs/reach-cac/timeline").json()
        assert timeline["steps"][-1] == 500 and timeline["weights"]["end-effector dx"][-1] == 1.4
        assert server.get("/api/runs/reach-cac/intervals/500").json()["weights"][0]["weight"] == 1.4

        evaluation = {**run.records("eval")[-1], "step": 600, "success_rate": 1.0}
        writer.append_eval(evaluation)
        tensors, metadata = run.load_policy_tensors(400)
        writer.save_policy(600, tensors, {"policy": metadata["policy"]})
        stream.next("run", until=lambda e: e["run"]["checkpoints"] == 3)
        metrics = server.get("/api/runs/reach-cac/metrics").json()
        assert metrics["steps"][-1] == 600 and metrics["success_rate"][-1] == 1.0
        assert server.get("/api/runs/reach-cac/checkpoints").json()[-1] == {"step": 600}

        create_run(growing_folder / "second", task_id=run.task_id, algo="sac", seed=1).close()
        stream.next("runs")
        assert [r["id"] for r in server.get("/api/runs").json()] == ["reach-cac", "second"]
        assert server.get("/api/runs/second/timeline").json()["steps"] == []
        assert server.get("/api/runs/second/intervals/0").status == 404
    finally:
        if writer is not None:
            writer.close()
        server.stop()
        stream.close()


def test_a_run_is_training_while_its_writer_holds_the_lock(tmp_path, start_server):
    writer = create_run(tmp_path / "runs" / "growing", task_id="metaworld/reach-v3")
    server = start_server(tmp_path / "runs")
    (summary,) = server.get("/api/runs").json()
    assert summary["training"] is True
    writer.close()
    (summary,) = server.get("/api/runs").json()
    assert summary["training"] is False  # the badge goes when training ends
