"""A run trained on a task this install does not have (a newer version's task, a plugin's): its
numbers are served as usual; what needs the task itself (recording, rendering, posing the 3D
scene) is a 4xx that names the task, and the server stays up.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Iterator
from pathlib import Path

import pytest
from hardening_support import (
    RENDERED_CHECKPOINT,
    RENDERED_FRAMES,
    SMALL_CHECKPOINTS,
    SMALL_INTERVALS,
    TASK_ID,
)
from support.server import Server

from cac_explain.runs.layout import ROLLOUTS_DIR

UNKNOWN_TASK = "metaworld/juggle-v9"
RUN_ID = "juggler"
UNRENDERED = SMALL_CHECKPOINTS[1]


@pytest.fixture(scope="module")
def unknown_task_server(
    tmp_path_factory: pytest.TempPathFactory, small_run: Path
) -> Iterator[Server]:
    """The small run (checkpoint 0 recorded and rendered) with run.json and the recorded rollout
    naming a task no registry has, as if it came from an install that has it."""
    run = tmp_path_factory.mktemp("unknown-task") / RUN_ID
    shutil.copytree(small_run, run)
    for path in (run / "run.json", *(run / ROLLOUTS_DIR).glob("*/rollout.json")):
        info = json.loads(path.read_text())
        assert info["task_id"] == TASK_ID
        path.write_text(json.dumps({**info, "task_id": UNKNOWN_TASK}))
    with Server(run) as server:
        yield server


def test_the_numbers_of_a_run_on_an_unknown_task_are_served(unknown_task_server):
    server = unknown_task_server
    (summary,) = server.get("/api/runs").json()
    assert (summary["id"], summary["task_id"]) == (RUN_ID, UNKNOWN_TASK)
    base = f"/api/runs/{RUN_ID}"
    for suffix in ("", "/timeline", "/metrics", "/stages", "/checkpoints", "/intervals/3"):
        reply = server.get(base + suffix)
        assert reply.status == 200, (suffix, reply.body[:300])
    assert len(server.get(base + "/timeline").json()["steps"]) == SMALL_INTERVALS
    # What was rendered before stays viewable: frames are files, not the task.
    scene = f"{base}/scenes/{RENDERED_CHECKPOINT}"
    assert server.get(f"{scene}/frames/{RENDERED_FRAMES - 1}").status == 200
    assert server.get(f"{scene}/rollout").status == 200


@pytest.mark.parametrize(
    ("method", "suffix"),
    [
        (b"POST", f"/scenes/{UNRENDERED}/render"),
        (b"POST", f"/scenes/{RENDERED_CHECKPOINT}/viser/0"),
    ],
)
def test_what_needs_the_task_is_a_4xx_naming_it(unknown_task_server, method, suffix):
    server = unknown_task_server
    reply = server.request(method, f"/api/runs/{RUN_ID}{suffix}")
    assert 400 <= reply.status < 500, (reply.status, reply.body[:300])
    assert UNKNOWN_TASK in reply.detail
    assert server.get("/api/runs").status == 200


def test_a_refused_render_leaves_no_job_behind(unknown_task_server):
    server = unknown_task_server
    scene = f"/api/runs/{RUN_ID}/scenes/{UNRENDERED}"
    assert server.post(f"{scene}/render").status == 409
    status = server.get(scene)
    assert status.status == 200, status.body[:300]
    assert (status.json()["rendered"], status.json()["job"]) == (False, None)
    assert server.get(f"{scene}/frames/0").status == 404
    assert server.process.poll() is None
