"""Post hoc reward-term fits of a real run's checkpoints (gym/Reacher-v5: dist + ctrl): stored in
the run, read back beside the training-time fits, skipped when stored, and the command line."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cac_explain import open_run
from cac_explain.cli import main
from cac_explain.explain.posthoc import run_jobs
from cac_explain.explain.term_fits import fit_and_save, fit_checkpoint, plan_term_fits
from cac_explain.training import Trainer, preset_config


@pytest.fixture(scope="module")
def reacher_run(tmp_path_factory):
    path = tmp_path_factory.mktemp("term-fits") / "reacher"
    config = preset_config(
        "fast", task_id="gym/Reacher-v5", algo="sac", total_steps=200, learning_starts=100,
        random_steps=100, causal_interval=100, causal_samples=100, causal_bootstrap=5,
        eval_every=200, eval_episodes=1, checkpoint_every=100, train_log_every=100,
        agent={"hidden_sizes": [16, 16], "batch_size": 16},
    )  # fmt: skip
    Trainer(config, path).run()
    return path


def test_every_checkpoint_is_fitted_stored_and_read_beside_the_training_fits(reacher_run):
    jobs, done = plan_term_fits([open_run(reacher_run)], samples=150)
    assert [job.step for job in jobs] == [100, 200] and done == 0
    assert {(job.method, job.prior, job.bootstrap) for job in jobs} == {("directlingam", "sink", 5)}
    run_jobs(jobs, work=fit_and_save)
    run = open_run(reacher_run)
    frame = run.term_weights
    posthoc = frame[frame["source"] == "post hoc"]
    assert sorted(posthoc["step"].unique()) == [100, 200]
    assert set(posthoc["term"]) == {"dist", "ctrl"} and posthoc["fallback_reason"].isna().all()
    assert len(frame[frame["source"] == "training"]) == len(posthoc)  # both steps, both terms
    assert run.reward_terms["names"] == ["dist", "ctrl"]
    # Stored with the settings they were made with: asked again, nothing is left to do.
    assert plan_term_fits([run], samples=150) == ([], 2)
    again, _ = plan_term_fits([run], samples=120)
    assert len(again) == 2  # other settings are fitted anew


def test_a_fit_is_the_same_when_made_again(reacher_run):
    (job, *_), _ = plan_term_fits([open_run(reacher_run)], steps=[200], samples=120, seed=3)
    first, second = fit_checkpoint(job), fit_checkpoint(job)
    for record in (first, second):
        record["fit"].pop("seconds")  # the fit's wall time
    assert json.dumps(first, sort_keys=True) == json.dumps(second, sort_keys=True)
    terms = first["fit"]["terms"]
    for fit in terms.values():
        np.testing.assert_allclose(np.mean(fit["weights"]), 1.0)
    assert first["reward_terms"]["additive"] and first["settings"]["samples"] == 120


def test_the_command_fits_a_folder_and_refuses_a_step_no_run_has(reacher_run, capsys):
    assert main(["term-weights", str(reacher_run), "--samples", "110", "--workers", "1",
                 "--no-progress"]) == 0  # fmt: skip
    assert "2 checkpoint fits to run, 0 stored already" in capsys.readouterr().err
    assert main(["term-weights", str(reacher_run), "--steps", "150"]) == 2
    assert "no run with declared reward terms has a checkpoint at step 150" in (
        capsys.readouterr().err
    )
