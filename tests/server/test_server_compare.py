"""/api/comparison and /api/sweeps on a real `cac-explain serve` of real run folders."""

import io
import shutil

import pandas as pd
import pytest
from support.runs import shipped_run
from support.server import Server

from cac_explain.runs.sweep_manifest import mark_trial_failed, write_sweep


@pytest.fixture(scope="module")
def sweep_folder(tmp_path_factory, trained_run):
    """A sweep of two trials: the trained reach run (finished) and one that failed to start;
    the shipped hammer runs beside it, outside the sweep."""
    folder = tmp_path_factory.mktemp("served")
    for algo in ("cac", "sac"):
        shutil.copytree(shipped_run(algo), folder / f"hammer-v3-{algo}-s0")
    sweep = folder / "reach-sweep"
    shutil.copytree(trained_run, sweep / "reach-cac-s0")
    trials = [
        {"trial_id": "reach-cac-s0", "task_id": "metaworld/reach-v3", "algo": "cac", "seed": 0,
         "overrides": {}, "total_steps": 400, "run_dir": "reach-cac-s0"},
        {"trial_id": "reach-sac-s0", "task_id": "metaworld/reach-v3", "algo": "sac", "seed": 0,
         "overrides": {}, "total_steps": 400, "run_dir": "reach-sac-s0"},
    ]  # fmt: skip
    grid = {"tasks": ["metaworld/reach-v3"], "algos": ["cac", "sac"], "seeds": 1}
    write_sweep(sweep, name="reach-sweep", trials=trials, grid=grid)
    mark_trial_failed(sweep, "reach-sac-s0", "RuntimeError: out of memory", attempts=3)
    return folder


@pytest.fixture(scope="module")
def compare_server(sweep_folder):
    with Server(sweep_folder) as server:
        yield server


def test_the_comparison_groups_every_served_run(compare_server):
    reply = compare_server.get("/api/comparison?reps=200")
    assert reply.status == 200, reply.body
    view = reply.json()
    assert view["tasks"] == ["metaworld/hammer-v3", "metaworld/reach-v3"]
    assert view["variants"] == ["cac", "sac"]
    assert sorted(view["run_ids"]) == ["hammer-v3-cac-s0", "hammer-v3-sac-s0", "reach-cac-s0"]
    assert {run["run_id"] for run in view["runs"]} == set(view["run_ids"])
    curve = next(c for c in view["curves"] if c["task_id"] == "metaworld/hammer-v3"
                 and c["variant"] == "sac" and c["metric"] == "success_rate")  # fmt: skip
    assert curve["steps"][-1] == 500_000 and len(curve["mean"]) == len(curve["steps"])
    # sac never ran reach, so the aggregates keep hammer only and say why.
    assert {a["n_tasks"] for a in view["aggregates"]} == {1}
    assert any("left out: metaworld/reach-v3" in w for w in view["warnings"])
    assert {t["variant"] for t in view["compute_time"]} == {"cac", "sac"}


def test_a_selection_and_its_downloads(compare_server):
    query = "runs=hammer-v3-cac-s0,hammer-v3-sac-s0&reps=200"
    view = compare_server.get(f"/api/comparison?{query}").json()
    assert view["tasks"] == ["metaworld/hammer-v3"] and not view["warnings"]
    csv = compare_server.get(f"/api/comparison/files/aggregates.csv?{query}")
    assert csv.status == 200 and "attachment" in csv.headers["content-disposition"]
    table = pd.read_csv(io.BytesIO(csv.body))
    assert sorted(table["variant"].unique()) == ["cac", "sac"] and len(table) == 8
    pdf = compare_server.get(f"/api/comparison/files/compute-time.pdf?{query}")
    assert pdf.status == 200 and pdf.body.startswith(b"%PDF")
    assert set(view["files"]) >= {"curves.parquet", "aggregates.svg", "runs.json"}


@pytest.mark.parametrize("metric", ["auto", "return"])
def test_every_file_the_card_links_to_downloads(compare_server, metric):
    """`curves` and `aggregates` are tables and figures: each name answers as its format says.
    Scored by return, Meta-World's runs have no fixed reference and so no aggregates: their
    figure is not offered."""
    query = f"runs=hammer-v3-cac-s0,hammer-v3-sac-s0&reps=200&metric={metric}"
    view = compare_server.get(f"/api/comparison?{query}").json()
    magic = {"pdf": b"%PDF", "png": b"\x89PNG", "svg": b"<?xml", "parquet": b"PAR1", "json": b"{"}
    assert ("aggregates.pdf" in view["files"]) == (metric == "auto")
    for name in view["files"]:
        reply = compare_server.get(f"/api/comparison/files/{name}?{query}")
        assert reply.status == 200, (name, reply.body[:200])
        fmt = name.rsplit(".", 1)[1]
        assert reply.body.startswith(magic.get(fmt, b"")), name


@pytest.mark.parametrize(
    ("path", "status", "says"),
    [
        ("/api/comparison?runs=nope", 404, "no runs"),
        ("/api/comparison?metric=speed", 422, ""),
        ("/api/comparison?reps=5", 422, ""),
        ("/api/comparison/files/..%2f..%2frun.json", 404, "Not Found"),
        ("/api/comparison/files/..", 404, "no comparison file"),
        ("/api/comparison/files/aggregates.exe", 404, "no comparison file"),
        ("/api/comparison?at_step=0", 422, ""),
    ],
)
def test_bad_requests_are_clear(compare_server, path, status, says):
    reply = compare_server.get(path)
    assert reply.status == status, reply.body
    assert says in reply.body.decode()


def test_sweeps_list_their_trials_with_states_and_run_ids(compare_server):
    sweeps = compare_server.get("/api/sweeps").json()
    assert [s["name"] for s in sweeps] == ["reach-sweep"]
    sweep = sweeps[0]
    assert sweep["counts"] == {"pending": 0, "running": 0, "finished": 1, "failed": 1}
    trials = {t["trial_id"]: t for t in sweep["trials"]}
    assert trials["reach-cac-s0"]["status"] == "finished"
    assert trials["reach-cac-s0"]["run_id"] == "reach-cac-s0"
    assert trials["reach-sac-s0"]["status"] == "failed" and trials["reach-sac-s0"]["run_id"] is None
    assert "out of memory" in trials["reach-sac-s0"]["error"]
