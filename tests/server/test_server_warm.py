"""`serve` warms the scene cache: checkpoints of a run nobody has looked at are rendered in the
background, without a request (real server, real renders of short hammer episodes)."""

import time

import pytest
from support.runs import HAMMER_STAGE_WEIGHTS, RunBuilder, staged_weights
from support.server import Server

INTERVAL = 1000


def untouched_run(path):
    """Two stages over 12 intervals, and untrained policies at steps 4000 and 12000."""
    rows = staged_weights(HAMMER_STAGE_WEIGHTS[:2], (6, 6), noise=0.02, seed=0)
    config = {"causal_interval": INTERVAL, "metaworld_episode_steps": 40}
    with RunBuilder(path, config=config) as run:
        for i, weights in enumerate(rows):
            run.interval((i + 1) * INTERVAL, weights)
        for step in (4000, 12000):
            run.policy(step, seed=step)
    return path


def scene(server, run_id, step):
    return server.get(f"/api/runs/{run_id}/scenes/{step}").json()


@pytest.mark.slow  # over 10 s; `make test-slow` (and CI) runs it
def test_untouched_checkpoints_are_rendered_without_a_request(tmp_path):
    run = untouched_run(tmp_path / "hammer")
    with Server(run, warm_cache=True) as server:
        run_id = server.get("/api/runs").json()[0]["id"]
        deadline = time.monotonic() + 120
        while not all(scene(server, run_id, step)["rendered"] for step in (4000, 12000)):
            assert time.monotonic() < deadline, scene(server, run_id, 12000)
            time.sleep(0.5)


def test_without_warming_nothing_is_rendered_unasked(tmp_path):
    run = untouched_run(tmp_path / "hammer")
    with Server(run) as server:  # the support wrapper passes --no-warm-cache
        run_id = server.get("/api/runs").json()[0]["id"]
        time.sleep(3)
        assert not any(scene(server, run_id, step)["recorded"] for step in (4000, 12000))
