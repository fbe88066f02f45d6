"""Stage checks stored in a group's runs, served by a real `cac-explain serve`: the group view's
aggregate, and each check answered as done without running it again."""

import pytest
from support.runs import checked_study
from support.server import Server

from cac_explain.explain.stage_checks import STAGE_CHECK_EPISODES


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    folder = tmp_path_factory.mktemp("study")
    checked = checked_study(folder)
    with Server(folder) as server:
        yield server, checked


def test_the_group_view_aggregates_the_stored_stage_checks(study):
    server, checked = study
    (group,) = server.get("/api/groups").json()
    checks = server.get(f"/api/groups/{group['id']}").json()["checks"]
    assert checks["expected"] == checks["done"] == 6
    assert {(p["run_id"], p["checkpoint"]) for p in checks["pairs"]} == {
        (run_id, step) for run_id, steps in checked.items() for step in steps
    }
    assert checks["weights_applied"] is True
    assert "(seed, stage)" in checks["sentence"]


def test_a_stored_check_is_answered_as_done_without_running(study):
    server, checked = study
    step = checked["hammer-cac-s0"][1]
    path = f"/api/runs/hammer-cac-s0/interventions?step={step}"
    reply = server.get(path).json()
    assert reply["state"] == "done" and reply["episodes"] == STAGE_CHECK_EPISODES
    assert reply["result"]["step"] == step and reply["result"]["settings"]["episodes"] == 10
    started = server.post(path).json()
    assert started["state"] == "done" and started["result"] == reply["result"]
    # Other settings are another check: not started until asked for.
    assert server.get(f"{path}&episodes=5").json()["state"] == "not_started"
    # A checkpoint with nothing stored keeps the page's default number of episodes.
    others = [c["step"] for c in server.get("/api/runs/hammer-cac-s0/checkpoints").json()]
    other = next(s for s in others if s not in checked["hammer-cac-s0"])
    bare = server.get(f"/api/runs/hammer-cac-s0/interventions?step={other}").json()
    assert bare["state"] == "not_started" and bare["episodes"] == 5


def test_a_lone_run_serves_its_own_stage_checks(tmp_path):
    checked = checked_study(tmp_path / "one", seeds=1)
    with Server(tmp_path / "one") as server:
        assert server.get("/api/groups").json() == []  # one seed is no group ...
        own = server.get("/api/runs/hammer-cac-s0/stage-checks").json()
        # ... but the checks stored at the starts of its own stages are served for it alone,
        # numbered as /stages numbers them (one segmentation of a run, one endpoint).
        stages = server.get("/api/runs/hammer-cac-s0/stages").json()["stages"]
        assert own["run_id"] == "hammer-cac-s0" and len(stages) == 3
        checks = own["checks"]
        assert checks["done"] == checks["expected"] == len(checked["hammer-cac-s0"])
        assert {pair["checkpoint"] for pair in checks["pairs"]} == set(checked["hammer-cac-s0"])
        for pair in checks["pairs"]:
            stage = stages[pair["stage"]]
            assert stage["start_step"] < pair["checkpoint"] <= stage["end_step"]
        assert server.get("/api/runs/nope/stage-checks").status == 404
        # The old address redirects to the new one.
        moved = server.get("/api/runs/hammer-cac-s0/interventions/stages")
        assert moved.status == 308
        assert moved.headers["location"] == "/api/runs/hammer-cac-s0/stage-checks"
