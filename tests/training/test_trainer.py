"""The training loop end to end: real envs, real run directories, small networks."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import torch

from cac_explain import open_run
from cac_explain.agents import Policy
from cac_explain.training import Trainer, preset_config

TINY = {"hidden_sizes": [32, 32], "batch_size": 32}


def tiny_config(task_id="gym/Pendulum-v1", algo="cac", **overrides):
    values = dict(
        task_id=task_id,
        algo=algo,
        total_steps=600,
        learning_starts=100,
        random_steps=100,
        causal_interval=200,
        causal_samples=200,
        eval_every=300,
        eval_episodes=1,
        checkpoint_every=300,
        train_log_every=100,
        agent=TINY,
    )
    values.update(overrides)
    return preset_config("paper", **values)


def test_short_cac_run_writes_every_record_kind(tmp_path):
    result = Trainer(tiny_config(), tmp_path / "run").run()
    assert result.steps == 600
    run = open_run(tmp_path / "run")
    assert run.task_id == "gym/Pendulum-v1" and run.algo == "cac"
    assert run.config["causal_interval"] == 200 and run.config["agent"]["hidden_sizes"] == [32, 32]
    assert run.timeline["step"].tolist() == [200, 400, 600]
    weights = run.timeline[[f"weights[{name}]" for name in run.action_names]].to_numpy()
    np.testing.assert_allclose(weights.mean(axis=1), 1.0)
    assert run.timeline["applied"].all()
    assert run.metrics["step"].tolist() == [300, 600]
    assert np.isfinite(run.metrics["mean_return"]).all()
    assert run.train_scalars["step"].tolist() == [100, 200, 300, 400, 500, 600]
    assert {"critic_loss", "actor_loss", "alpha"} <= set(run.train_scalars.columns)
    assert [step for step, _ in run.checkpoints] == [300, 600]


def test_hooks_see_every_record_as_the_run_stores_it(tmp_path):
    from cac_explain.training import TrainingHook

    class Recorder(TrainingHook):
        def __init__(self):
            self.events = []

        def on_training_start(self, trainer):
            self.events.append(("start", trainer.step))

        def on_train_record(self, trainer, record, progress):
            assert progress.step == record["step"] == trainer.step
            self.events.append(("train", dict(record)))

        def on_causal_step(self, trainer, record):
            self.events.append(("timeline", dict(record)))

        def on_evaluation(self, trainer, record):
            self.events.append(("eval", dict(record)))

        def on_checkpoint(self, trainer, step):
            self.events.append(("checkpoint", step))

        def on_training_end(self, trainer):
            self.events.append(("end", trainer.step))

    recorder = Recorder()
    Trainer(tiny_config(), tmp_path / "run", hooks=[recorder]).run()
    run = open_run(tmp_path / "run")
    events = recorder.events
    assert events[0] == ("start", 0) and events[-1] == ("end", 600)
    for stream in ("train", "timeline", "eval"):
        seen = [record for kind, record in events if kind == stream]
        assert json.loads(json.dumps(seen)) == run.records(stream)
    assert [step for kind, step in events if kind == "checkpoint"] == [300, 600]


def test_a_fast_hammer_run_fixes_its_configuration_and_updates_during_the_warm_up(tmp_path):
    from cac_explain.envs import make

    config = preset_config(
        "fast", task_id="metaworld/hammer-v3", total_steps=400, causal_interval=200,
        causal_samples=200, eval_every=400, eval_episodes=1, checkpoint_every=400,
        train_log_every=100, agent={"hidden_sizes": [16, 16, 16], "batch_size": 32},
    )  # fmt: skip
    Trainer(config, tmp_path / "run").run()
    run = open_run(tmp_path / "run")
    assert run.config["task_variation"] == "fixed" and run.config["random_steps"] == 10_000
    assert run.config["learning_starts"] == 32
    # Every step so far is a random-action step, and the updates already run (ACE's warm-up).
    assert run.train_scalars["updates"].tolist() == [100 - 32, 200 - 32, 300 - 32, 400 - 32]
    training = make(run.task_id, **run.train_config.task_options())
    evaluation = make(run.task_id, **run.train_config.task_options(evaluation=True))
    start, _ = training.reset(seed=11)
    np.testing.assert_array_equal(start, evaluation.reset(seed=2**30)[0])
    np.testing.assert_array_equal(start, training.reset(seed=12)[0])


def test_checkpoints_load_and_act_in_the_task(tmp_path):
    Trainer(tiny_config(total_steps=300), tmp_path / "run").run()
    run = open_run(tmp_path / "run")
    tensors, metadata = run.load_policy_tensors(300)
    policy = Policy.from_state_dict(tensors, metadata["policy"])
    from cac_explain.envs import make

    task = make(run.task_id, seed=0)
    observation, _ = task.reset()
    action = policy.act(observation, deterministic=True)
    assert action.shape == task.action_space.shape and np.all(np.abs(action) <= 1.0)


@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_baselines_record_but_do_not_apply_causal_weights(tmp_path, algo):
    Trainer(tiny_config(algo=algo, total_steps=400), tmp_path / algo).run()
    run = open_run(tmp_path / algo)
    assert run.timeline["step"].tolist() == [200, 400]
    assert not run.timeline["applied"].any()


def test_metaworld_run_names_its_dimensions(tmp_path):
    config = tiny_config(
        "metaworld/reach-v3", total_steps=200, causal_interval=100, causal_samples=100,
        eval_every=200, checkpoint_every=200, learning_starts=50, random_steps=50,
    )  # fmt: skip
    Trainer(config, tmp_path / "reach").run()
    run = open_run(tmp_path / "reach")
    assert run.action_names[-1] == "gripper effort"
    assert "weights[gripper effort]" in run.timeline.columns
    assert run.metrics["success_rate"].between(0, 1).all()
    assert run.timeline["dropped_columns"].map(len).min() > 0  # the absent second object


def _bf16_hardware(monkeypatch, present):
    # The CPU's bf16 probes, as on a machine with (AMX) or without (AVX2 only) native bf16.
    for probe in ("_is_amx_tile_supported", "_is_avx512_bf16_supported"):
        monkeypatch.setattr(torch.cpu, probe, lambda: present)


def test_a_run_records_the_precision_it_trains_in_and_keeps_it_on_resume(tmp_path, monkeypatch):
    config = tiny_config(device="cpu")
    assert config.agent.bf16  # asked for
    _bf16_hardware(monkeypatch, False)
    trainer = Trainer(config, tmp_path / "fp32")
    trainer.writer.close()
    assert not trainer.agent.bf16
    assert open_run(tmp_path / "fp32").config["agent"]["bf16"] is False  # as it trains

    _bf16_hardware(monkeypatch, True)
    Trainer(tiny_config(device="cpu", total_steps=300), tmp_path / "bf16").run()
    assert open_run(tmp_path / "bf16").config["agent"]["bf16"] is True
    _bf16_hardware(monkeypatch, False)
    with pytest.raises(ValueError, match="switch to fp32 mid-run"):
        Trainer.resume(tmp_path / "bf16")
    _bf16_hardware(monkeypatch, True)  # the refusal left the run as it was
    trainer = Trainer.resume(tmp_path / "bf16", total_steps=600)
    assert trainer.step == 300 and trainer.agent.bf16
    trainer.writer.close()


def test_resume_of_a_finished_run_extends_it(tmp_path):
    Trainer(tiny_config(total_steps=300), tmp_path / "run").run()
    trainer = Trainer.resume(tmp_path / "run", total_steps=600)
    assert trainer.step == 300
    trainer.run()
    run = open_run(tmp_path / "run")
    assert run.timeline["step"].tolist() == [200, 400, 600]
    assert run.metrics["step"].tolist() == [300, 600]
    # wall_seconds counts the whole training across the resume: it never restarts from zero.
    wall = run.train_scalars["wall_seconds"].to_numpy()
    assert np.all(np.diff(wall) > 0) and wall[0] > 0


def test_a_finished_run_extended_with_resume_equals_one_trained_in_one_go(tmp_path):
    # The budget can grow after a run finished, as the hammer study's will. The first part
    # ends on an episode boundary (Pendulum's episodes are 200 steps; the study's 25k-step
    # checkpoints are on Meta-World's 200-step boundaries too): a resume starts a new episode.
    # With the dormancy reset on (resets at updates 100, 200, ...), so resuming across resets
    # is exact too.
    agent = {**TINY, "dormancy_reset": True, "dormancy_reset_interval": 100,
             "dormancy_reset_after": 50}  # fmt: skip
    parts = {"agent": agent, "eval_every": 200, "checkpoint_every": 200}
    Trainer(tiny_config(total_steps=800, **parts), tmp_path / "one-go").run()
    Trainer(tiny_config(total_steps=400, **parts), tmp_path / "extended").run()
    Trainer.resume(tmp_path / "extended", total_steps=800).run()
    one_go, extended = open_run(tmp_path / "one-go"), open_run(tmp_path / "extended")
    assert one_go.train_scalars["dormancy_resets"].iloc[-1] == 6
    timing = ["steps_per_s", "wall_seconds", "causal_seconds_total"]
    for stream in ("train", "eval", "timeline"):
        ours, theirs = one_go.records(stream), extended.records(stream)
        assert len(ours) == len(theirs) > 0
        for a, b in zip(ours, theirs, strict=True):
            assert {k: v for k, v in a.items() if k not in timing and "seconds" not in k} == {
                k: v for k, v in b.items() if k not in timing and "seconds" not in k
            }


def train_command(run_dir, *extra):
    return [
        sys.executable, "-m", "cac_explain", "train", "gym/Pendulum-v1", "--run", str(run_dir),
        "--steps", "1500", "--learning-starts", "100", "--random-steps", "100",
        "--causal-interval", "100", "--causal-samples", "100", "--eval-every", "500",
        "--eval-episodes", "1",
        "--checkpoint-every", "300", "--train-log-every", "100", "--hidden", "32,32",
        "--batch-size", "32", "--no-progress", *extra,
    ]  # fmt: skip


def test_sigkill_then_resume_gives_a_continuous_timeline(tmp_path):
    run_dir = tmp_path / "run"
    process = subprocess.Popen(train_command(run_dir), stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    try:
        while time.monotonic() < deadline:
            markers = list((run_dir / "resume").glob("state-*.json")) if run_dir.exists() else []
            if markers and (run_dir / "timeline.jsonl").read_text().count("\n") >= 5:
                break
            time.sleep(0.05)
        else:
            pytest.fail("the trainer wrote no checkpoint in time")
    finally:
        os.kill(process.pid, signal.SIGKILL)
        process.wait()
    interrupted = open_run(run_dir)
    assert len(interrupted.timeline) >= 5  # readable after the kill, records past the checkpoint

    finished = subprocess.run(
        train_command(run_dir, "--resume"), capture_output=True, text=True, timeout=300
    )
    assert finished.returncode == 0, finished.stderr
    assert json.loads(finished.stdout.strip().splitlines()[-1])["steps"] == 1500
    run = open_run(run_dir)
    assert run.timeline["step"].tolist() == list(range(100, 1501, 100))
    assert run.metrics["step"].tolist() == [500, 1000, 1500]
    assert run.train_scalars["step"].tolist() == list(range(100, 1501, 100))
    assert [s for s, _ in run.checkpoints] == list(range(300, 1501, 300))
    assert not run.warnings


def test_sigterm_checkpoints_the_current_step_and_resume_continues(tmp_path):
    run_dir = tmp_path / "run"
    process = subprocess.Popen(train_command(run_dir), stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        timeline = run_dir / "timeline.jsonl"
        if timeline.exists() and timeline.read_text().count("\n") >= 4:
            break
        time.sleep(0.05)
    process.send_signal(signal.SIGTERM)
    assert process.wait(timeout=60) == 130
    stopped = open_run(run_dir)
    last_record = stopped.train_scalars["step"].max()
    # The stop saved a checkpoint at the step it had reached, not at the last multiple of 300.
    assert stopped.checkpoints[-1][0] >= last_record
    finished = subprocess.run(
        train_command(run_dir, "--resume"), capture_output=True, text=True, timeout=300
    )
    assert finished.returncode == 0, finished.stderr
    run = open_run(run_dir)
    assert run.timeline["step"].tolist() == list(range(100, 1501, 100))


def test_unknown_task_is_a_clear_cli_error(tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "cac_explain", "train", "metaworld/hamer-v3", "--run",
         str(tmp_path / "x"), "--no-progress"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert result.returncode == 2
    assert "hammer-v3" in result.stderr  # the suggestion
    assert not (tmp_path / "x").exists()
