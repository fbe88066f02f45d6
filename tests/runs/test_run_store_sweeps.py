"""The sweep manifest: sweep.json round trip, trial states derived from disk, find_sweeps."""

import json

import pytest
import torch

from cac_explain.runs import (
    RunWriter,
    SweepFormatError,
    clear_trial_status,
    find_runs,
    find_sweeps,
    mark_trial_failed,
    read_sweep,
    write_sweep,
)
from cac_explain.runs import sweep_manifest as sweeps_module

GRID = {"tasks": ["gym/Pendulum-v1"], "algos": ["cac", "sac"], "seeds": [0], "overrides": {}}


def trial(algo, total_steps=100):
    return {
        "trial_id": f"gym-Pendulum-v1_{algo}_s0",
        "task_id": "gym/Pendulum-v1",
        "algo": algo,
        "seed": 0,
        "overrides": {"causal_interval": 50},
        "total_steps": total_steps,
        "run_dir": f"gym-Pendulum-v1_{algo}_s0",
    }


def new_run(path, algo):
    return RunWriter.create(
        path,
        task_id="gym/Pendulum-v1",
        algo=algo,
        config={"total_steps": 100},
        seed=0,
        action_names=["torque"],
        observation_names=["cos", "sin", "velocity"],
    )


def save_policy(writer, step):
    writer.save_policy(step, {"w": torch.zeros(2)})


def test_manifest_round_trip(tmp_path):
    path = write_sweep(tmp_path, name="demo", grid=GRID, trials=[trial("cac"), trial("sac")])
    manifest = json.loads(path.read_text())
    assert manifest["format"] == "cac-explain/sweep"
    assert manifest["format_version"] == 1
    assert manifest["trials"][0]["run_dir"] == "gym-Pendulum-v1_cac_s0"
    assert not list(tmp_path.glob(".*tmp-*"))  # the atomic write left no temp file

    sweep = read_sweep(tmp_path)
    assert sweep.name == "demo"
    assert sweep.grid == GRID
    assert [t.algo for t in sweep.trials] == ["cac", "sac"]
    first = sweep.trials[0]
    assert first.run_dir == tmp_path / "gym-Pendulum-v1_cac_s0"
    assert first.run_dir.is_absolute()
    assert (first.trial_id, first.task_id, first.seed) == (
        "gym-Pendulum-v1_cac_s0",
        "gym/Pendulum-v1",
        0,
    )
    assert first.overrides == {"causal_interval": 50}
    assert first.status == "pending"
    assert read_sweep(path).trials == sweep.trials  # the file itself names the sweep too


def test_rewriting_keeps_the_created_time(tmp_path):
    write_sweep(tmp_path, name="demo", grid=GRID, trials=[trial("cac")], created="2020-01-01")
    created = read_sweep(tmp_path).created
    write_sweep(tmp_path, name="demo", grid=GRID, trials=[trial("cac")], created=created)
    assert read_sweep(tmp_path).created == "2020-01-01"


def test_states_come_from_the_run_directories(tmp_path):
    write_sweep(tmp_path, name="demo", grid=GRID, trials=[trial("cac"), trial("sac")])
    cac_dir, sac_dir = (tmp_path / t["run_dir"] for t in (trial("cac"), trial("sac")))

    writer = new_run(cac_dir, "cac")
    save_policy(writer, 50)
    assert [t.status for t in read_sweep(tmp_path).trials] == ["running", "pending"]
    save_policy(writer, 100)
    writer.close()
    sweep = read_sweep(tmp_path)
    assert sweep.trials[0].status == "finished"
    assert sweep.trials[0].checkpoint_step == 100

    # Stopped part-way with its lock released: waiting to be resumed.
    with new_run(sac_dir, "sac") as writer:
        save_policy(writer, 50)
    assert read_sweep(tmp_path).trials[1].status == "pending"
    mark_trial_failed(tmp_path, trial("sac")["trial_id"], "RuntimeError: boom", attempts=3)
    failed = read_sweep(tmp_path).trials[1]
    assert (failed.status, failed.error) == ("failed", "RuntimeError: boom")
    assert failed.checkpoint_step == 50
    assert read_sweep(tmp_path).counts() == {"pending": 0, "running": 0, "finished": 1, "failed": 1}

    clear_trial_status(tmp_path, trial("sac")["trial_id"])
    assert read_sweep(tmp_path).trials[1].status == "pending"
    # The status files stay out of the run listing.
    assert find_runs(tmp_path) == sorted([cac_dir, sac_dir])


def test_a_finished_run_being_reopened_is_running(tmp_path):
    write_sweep(tmp_path, name="demo", grid=GRID, trials=[trial("cac")])
    with new_run(tmp_path / trial("cac")["run_dir"], "cac") as writer:
        save_policy(writer, 100)
    writer, _ = RunWriter.resume(tmp_path / trial("cac")["run_dir"])
    with writer:
        assert read_sweep(tmp_path).trials[0].status == "running"


def test_running_without_proc_locks_probes_the_lock(tmp_path, monkeypatch):
    # Off Linux there is no /proc/locks: the reader tries the lock itself.
    monkeypatch.setattr(sweeps_module, "held_flock_inodes", lambda: None)
    write_sweep(tmp_path, name="demo", grid=GRID, trials=[trial("cac")])
    with new_run(tmp_path / trial("cac")["run_dir"], "cac"):
        assert read_sweep(tmp_path).trials[0].status == "running"
    assert read_sweep(tmp_path).trials[0].status == "pending"


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"run_dir": "../elsewhere"}, "not inside the sweep"),
        ({"run_dir": "/etc"}, "not inside the sweep"),
        ({"trial_id": ".hidden"}, "not a plain name"),
        ({"seed": True}, "seed must be int"),
        ({"overrides": []}, "overrides must be dict"),
    ],
)
def test_bad_trials_are_refused(tmp_path, change, message):
    with pytest.raises(SweepFormatError, match=message):
        write_sweep(tmp_path, name="demo", grid=GRID, trials=[{**trial("cac"), **change}])
    # A hand-edited manifest is refused by the reader the same way.
    write_sweep(tmp_path, name="demo", grid=GRID, trials=[trial("cac")])
    manifest = json.loads((tmp_path / "sweep.json").read_text())
    manifest["trials"][0].update(change)
    (tmp_path / "sweep.json").write_text(json.dumps(manifest))
    with pytest.raises(SweepFormatError, match=message):
        read_sweep(tmp_path)


def test_duplicate_trial_ids_are_refused(tmp_path):
    with pytest.raises(ValueError, match="unique"):
        write_sweep(tmp_path, name="demo", grid=GRID, trials=[trial("cac"), trial("cac")])


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("{not json", "not valid JSON"),
        ('{"format": "something-else"}', "not a cac-explain/sweep"),
        ('{"format": "cac-explain/sweep", "format_version": 2, "trials": []}', "version 2"),
        ('{"format": "cac-explain/sweep", "format_version": 1, "trials": {}}', "must be a list"),
    ],
)
def test_unreadable_manifests_are_refused(tmp_path, content, message):
    (tmp_path / "sweep.json").write_text(content)
    with pytest.raises(SweepFormatError, match=message):
        read_sweep(tmp_path)


def test_missing_manifest(tmp_path):
    with pytest.raises(FileNotFoundError):
        read_sweep(tmp_path)


def test_find_sweeps(tmp_path):
    for name in ("b", "a", "nested/c"):
        write_sweep(tmp_path / name, name=name, grid=GRID, trials=[trial("cac")])
    with new_run(tmp_path / "lone-run", "cac"):
        pass
    (tmp_path / ".hidden").mkdir()
    write_sweep(tmp_path / ".hidden", name="h", grid=GRID, trials=[trial("cac")])
    assert find_sweeps(tmp_path) == [tmp_path / "a", tmp_path / "b", tmp_path / "nested/c"]
