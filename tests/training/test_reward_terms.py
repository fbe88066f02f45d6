"""Reward-term weights at every causal step of a real run on a task with declared terms
(gym/Reacher-v5: dist + ctrl, 50-step episodes, so a resume at 200 steps is on an episode
boundary), kept exactly across a resume, and read back by the run."""

from __future__ import annotations

import json

import numpy as np
from safetensors.torch import load_file, save_file
from support.runs import tiny_reacher_config

from cac_explain import open_run
from cac_explain.runs.layout import resume_paths
from cac_explain.training import Trainer

TASK = "gym/Reacher-v5"


def test_every_causal_step_fits_the_declared_terms_and_the_run_reads_them(tmp_path):
    Trainer(tiny_reacher_config(), tmp_path / "run").run()
    run = open_run(tmp_path / "run")
    assert run.reward_terms["names"] == ["dist", "ctrl"] and run.reward_terms["additive"]
    frame = run.term_weights
    assert sorted(frame["step"].unique()) == [100, 200, 300]
    assert set(frame["term"]) == {"dist", "ctrl"}
    assert len(frame) == 3 * 2 * len(run.action_names)
    assert (frame["source"] == "training").all() and frame["fallback_reason"].isna().all()
    weights = frame.pivot_table(index=["step", "term"], columns="dimension", values="weight")
    np.testing.assert_allclose(weights.mean(axis=1), 1.0)  # normalised as the total's
    # Percentile intervals of the 5 resamples (they need not contain the estimate itself).
    assert (frame["weight_lo"] <= frame["weight_hi"]).all() and frame["weight_lo"].notna().all()
    shares = frame.groupby("term")["variance_share"].first()
    assert ((shares >= 0) & (shares <= 1)).all()


def test_a_resumed_run_fits_the_same_terms_as_one_trained_in_one_go(tmp_path):
    Trainer(tiny_reacher_config(), tmp_path / "one-go").run()
    Trainer(tiny_reacher_config(total_steps=200), tmp_path / "resumed").run()
    Trainer.resume(tmp_path / "resumed", total_steps=300).run()
    one_go, resumed = (open_run(tmp_path / name).term_weights for name in ("one-go", "resumed"))
    assert one_go.equals(resumed)


def test_a_resume_state_without_terms_still_loads_and_says_what_is_missing(tmp_path):
    run_dir = tmp_path / "run"
    # D_c at step 300 is the 200 newest transitions: 100 from before the resume.
    Trainer(tiny_reacher_config(total_steps=200, causal_samples=200), run_dir).run()
    # As a state written before the terms were kept: none of its tensors are terms.
    tensors_path, marker_path = resume_paths(run_dir, 200)
    tensors = {k: v for k, v in load_file(tensors_path).items() if not k.startswith("terms.")}
    save_file(tensors, tensors_path)
    marker = json.loads(marker_path.read_text())
    marker_path.write_text(json.dumps({**marker, "tensors_bytes": tensors_path.stat().st_size}))
    Trainer.resume(run_dir, total_steps=300).run()
    frame = open_run(run_dir).term_weights
    late = frame[frame["step"] == 300]
    assert late["fallback_reason"].str.contains("NaN").all() and late["weight"].isna().all()
    assert frame[frame["step"] < 300]["fallback_reason"].isna().all()


def test_a_causal_computation_without_term_fits_records_no_terms(tmp_path):
    # ACE's raw computation fits the whole graph of raw columns: no design a term could share.
    Trainer(tiny_reacher_config(total_steps=100, causal_prior="raw"), tmp_path / "raw").run()
    run = open_run(tmp_path / "raw")
    assert run.reward_terms is None and run.term_weights.empty
    assert len(run.timeline) == 1 and "terms" not in run.records("timeline")[0]
