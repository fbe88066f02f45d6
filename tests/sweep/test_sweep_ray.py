"""Sweeps on a real local Ray instance, started once for the module: a tiny grid end to end,
re-running it, a worker killed mid-trial, and a trial that fails every time."""

import json
import time

import psutil
import pytest
import ray
from sweep_support import TINY_SETS, WorkerKiller, set_args

from cac_explain import open_run
from cac_explain.cli import main
from cac_explain.compare import compare_runs
from cac_explain.runs import find_runs, read_sweep
from cac_explain.sweep import connect, expand_grid, parse_set, run_sweep

TASKS = "gym/Pendulum-v1,dmc/cartpole-swingup"


@pytest.fixture(scope="module", autouse=True)
def local_ray():
    """One local Ray instance for every test here (its start-up takes seconds); the sweeps see
    it initialised and leave it running. Afterwards no Ray process may be left."""
    before = {child.pid for child in psutil.Process().children(recursive=True)}
    assert connect(None)
    yield
    ray.shutdown()
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        left = [p for p in psutil.Process().children(recursive=True) if p.pid not in before]
        if not left:
            break
        time.sleep(0.5)
    assert not left, f"Ray processes left after shutdown: {[p.name() for p in left]}"


def sweep_args(out, *extra):
    return ["sweep", "--tasks", TASKS, "--algos", "cac,sac", "--seeds", "2", "--steps", "300",
            *set_args(), "--out", str(out), "--progress-every", "5", *extra]  # fmt: skip


def summary(capsys):
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def test_tiny_sweep_end_to_end_and_rerun(tmp_path, capsys):
    out = tmp_path / "sweep"
    assert main(sweep_args(out)) == 0
    assert summary(capsys)["finished"] == 8

    sweep = read_sweep(out)
    assert len(sweep.trials) == 8
    assert {t.status for t in sweep.trials} == {"finished"}
    assert sorted(t.run_dir for t in sweep.trials) == find_runs(out)
    combos = {(t.task_id, t.algo, t.seed) for t in sweep.trials}
    assert combos == {
        (task, algo, seed)
        for task in TASKS.split(",")
        for algo in ("cac", "sac")
        for seed in (0, 1)
    }
    for trial in sweep.trials:
        run = open_run(trial.run_dir, strict=True)
        assert (run.task_id, run.algo, run.seed) == (trial.task_id, trial.algo, trial.seed)
        assert run.config["total_steps"] == 300
        assert run.config["agent"]["hidden_sizes"] == [32, 32]
        assert [step for step, _ in run.checkpoints] == [150, 300]
        assert run.metrics["step"].tolist() == [150, 300]
        assert run.timeline["step"].tolist() == [100, 200, 300]
    manifest = json.loads((out / "sweep.json").read_text())
    assert manifest["grid"]["seeds"] == [0, 1]
    assert manifest["grid"]["overrides"]["total_steps"] == 300

    started = time.monotonic()
    assert main(sweep_args(out)) == 0
    assert time.monotonic() - started < 5
    assert summary(capsys) == {
        "sweep": str(out),
        "trials": 8,
        "skipped": 8,
        "wall_seconds": pytest.approx(0, abs=2),
    }
    assert json.loads((out / "sweep.json").read_text())["created"] == manifest["created"]

    # The sweep's runs compare into curves and aggregates with intervals (cac-explain compare).
    comparison = compare_runs([out], reps=200)
    assert comparison.variants == ["cac", "sac"] and comparison.score_metric == "return"
    assert comparison.tasks == sorted(TASKS.split(","))
    assert set(comparison.curves["n_seeds"]) == {2}
    assert (comparison.curves["low"] <= comparison.curves["mean"] + 1e-12).all()
    assert (comparison.curves["mean"] <= comparison.curves["high"] + 1e-12).all()
    aggregates = comparison.aggregates
    # Only DeepMind Control's returns have a fixed reference: Pendulum's runs get no score.
    assert len(aggregates) == 8 and set(aggregates["n_tasks"]) == {1}
    assert set(aggregates["n_runs"]) == {2} and set(aggregates["interval"]) == {"seeds' range"}
    assert any("gym/Pendulum-v1" in warning for warning in comparison.warnings)
    assert (aggregates["low"] <= aggregates["estimate"]).all()
    assert (aggregates["estimate"] <= aggregates["high"]).all()
    assert set(comparison.compute_time["n_runs"]) == {2}
    assert (comparison.compute_time["wall_hours"] > 0).all()


@pytest.mark.slow  # over 10 s; `make test-slow` (and CI) runs it
def test_killed_worker_is_retried_and_resumes_from_its_checkpoint(tmp_path):
    overrides = parse_set([*TINY_SETS, "total_steps=3000", "checkpoint_every=500"])
    trials = expand_grid(["gym/Pendulum-v1"], ["cac"], [0], overrides=overrides)
    run_dir = tmp_path / "sweep" / trials[0].run_dir
    killer = WorkerKiller(run_dir, after_step=500)
    killer.start()
    lines = []
    result = run_sweep(tmp_path / "sweep", trials, grid={}, max_retries=1, write=lines.append)
    killer.join()

    assert killer.killed_pid is not None
    outcome = result.outcomes[trials[0].trial_id]
    assert outcome.state == "finished"
    assert outcome.attempts == 2
    assert "Worker" in outcome.errors[0] or "died" in outcome.errors[0], outcome.errors
    assert any("retrying" in line for line in lines)
    # The second attempt continued from the checkpoint the first one left, not from step 0.
    assert outcome.start_step is not None and outcome.start_step >= killer.killed_at_step >= 500
    run = open_run(run_dir, strict=True)
    assert run.checkpoints[-1][0] == 3000
    steps = run.train_scalars["step"].tolist()
    assert steps == sorted(set(steps)) and steps[-1] == 3000
    assert read_sweep(tmp_path / "sweep").trials[0].status == "finished"


def test_trial_failing_every_time_is_reported_then_resumed(tmp_path, capsys):
    out = tmp_path / "sweep"
    args = ["sweep", "--tasks", "gym/Pendulum-v1", "--algos", "cac,sac", "--seeds", "1",
            "--steps", "150", *set_args(), "--out", str(out), "--max-retries", "1"]  # fmt: skip
    # A file where the CAC trial's run directory must go: its trainer cannot create the run.
    out.mkdir()
    blocker = out / "gym-Pendulum-v1_cac_s0"
    blocker.write_text("in the way")
    assert main(args) == 1
    captured = capsys.readouterr()
    assert "1 trial(s) failed" in captured.err
    assert "gym-Pendulum-v1_cac_s0 (2 attempts): RunExistsError" in captured.err
    status = {t.algo: t for t in read_sweep(out).trials}
    assert status["sac"].status == "finished"
    assert status["cac"].status == "failed"
    assert "RunExistsError" in status["cac"].error

    blocker.unlink()
    assert main(args) == 0
    assert summary(capsys)["finished"] == 1  # the SAC trial was skipped
    assert {t.status for t in read_sweep(out).trials} == {"finished"}
