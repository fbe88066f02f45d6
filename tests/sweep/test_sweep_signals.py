"""A signal to the sweep's driver stops the trials at a checkpoint of their current step."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest
from sweep_support import set_args

from cac_explain import open_run
from cac_explain.runs import read_sweep


def newest_train_step(run_dir) -> int:
    try:
        lines = (run_dir / "train.jsonl").read_text().splitlines()
    except FileNotFoundError:
        return 0
    return int(json.loads(lines[-1])["step"]) if lines else 0


@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_checkpoints_the_running_trials_and_a_rerun_finishes_them(tmp_path, signum):
    out = tmp_path / "sweep"
    # No periodic checkpoint before the end: any checkpoint before it is the signal's.
    sets = set_args("checkpoint_every=100000", "eval_every=100000")
    command = [sys.executable, "-m", "cac_explain", "sweep", "--tasks", "gym/Pendulum-v1",
               "--algos", "cac", "--seeds", "1", "--steps", "5000", *sets,
               "--out", str(out)]  # fmt: skip
    # A background job's SIGINT is ignored by default; the driver must not depend on that.
    driver = subprocess.Popen(
        command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN),
    )  # fmt: skip
    run_dir = out / "gym-Pendulum-v1_cac_s0"
    deadline = time.monotonic() + 180
    while newest_train_step(run_dir) < 300:
        assert driver.poll() is None, driver.communicate()
        assert time.monotonic() < deadline, "the trial never started training"
        time.sleep(0.2)
    os.kill(driver.pid, signum)
    _, stderr = driver.communicate(timeout=120)
    assert driver.returncode == 130, stderr
    assert "interrupted" in stderr

    run = open_run(run_dir, strict=True)
    stopped_at = run.checkpoints[-1][0]
    assert 300 <= stopped_at < 5000  # the step the signal found, checkpointed
    assert read_sweep(out).trials[0].status == "pending"

    rerun = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert rerun.returncode == 0, rerun.stderr
    run = open_run(run_dir, strict=True)
    assert run.checkpoints[-1][0] == 5000
    steps = run.train_scalars["step"].tolist()
    assert steps == sorted(set(steps)) and steps[-1] == 5000
