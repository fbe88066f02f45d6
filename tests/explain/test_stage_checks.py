"""The interventional check at every stage over seeds: which checkpoints, stored checks, the
aggregate over (seed, stage) pairs, and the CLI, on real runs and real rollouts."""

import json
import subprocess
import sys

import pytest
from support.runs import staged_seed_run

from cac_explain.explain.groups import group_stages, seed_series
from cac_explain.explain.stage_checks import (
    StageCheckRun,
    StagePair,
    aggregate,
    check_group,
    stage_checkpoints,
    stage_pairs,
    stored_check,
)
from cac_explain.runs import open_run
from cac_explain.runs.layout import CHECKS_DIR

SHORT = 5  # env steps per check episode: real rollouts, kept short


@pytest.fixture(scope="module")
def group(tmp_path_factory):
    folder = tmp_path_factory.mktemp("study")
    runs = []
    for seed in range(2):
        path = staged_seed_run(folder / f"hammer-cac-s{seed}", seed=seed, policy_every=2)
        runs.append(open_run(path))
    stages = group_stages([seed_series(run) for run in runs], runs[0].action_names)
    return folder, [StageCheckRun.of(run) for run in runs], stages


NO_EVIDENCE = "no evidence that the weights rank dimensions by their effect"


def pair(rho, stage=0, run_id="a"):
    return StagePair(
        run_id=run_id, seed=0, stage=stage, checkpoint=1000, rho=rho, p_value=None,
        weights_applied=True,
    )  # fmt: skip


def test_each_stage_is_checked_at_its_first_checkpoint_with_that_stages_weights(group):
    _, runs, stages = group
    assert len(stages) == 3
    run = runs[0]
    chosen = stage_checkpoints(run, stages)
    timeline, checkpoints = run.timeline_steps, run.checkpoint_steps
    for stage, checkpoint in zip(stages, chosen, strict=True):
        first_record = min(s for s in timeline if s > stage.start_step)
        assert checkpoint == min(s for s in checkpoints if s >= first_record)
        assert checkpoint <= stage.end_step


def test_a_stage_without_a_checkpoint_is_skipped(tmp_path):
    path = staged_seed_run(tmp_path / "one", policy_every=100)  # no checkpoint at all
    run = open_run(path)
    stages = group_stages([seed_series(run)], run.action_names)
    assert stage_checkpoints(StageCheckRun.of(run), stages) == [None] * len(stages)
    assert stage_pairs([StageCheckRun.of(run)], stages) == ([], [])


def test_checks_are_run_stored_and_not_run_again(group):
    folder, runs, stages = group
    first = check_group(runs, stages, max_episode_steps=SHORT)
    assert first.expected == 6 and len(first.pairs) == 6
    assert {p.run_id for p in first.pairs} == {"hammer-cac-s0", "hammer-cac-s1"}
    assert first.weights_applied is True
    stored = sorted((folder / "hammer-cac-s0" / CHECKS_DIR).iterdir())
    assert len(stored) == 3 and all(p.name.endswith(f"-max{SHORT}.json") for p in stored)
    record = json.loads(stored[0].read_text())
    assert record["settings"]["max_episode_steps"] == SHORT and "run_path" not in record
    stamps = {p: p.stat().st_mtime_ns for p in stored}
    again = check_group(runs, stages, max_episode_steps=SHORT)
    assert again.pairs == first.pairs
    assert {p: p.stat().st_mtime_ns for p in stored} == stamps


def test_a_torn_or_other_check_is_not_taken_as_stored(group):
    folder, runs, stages = group
    run_path = folder / "hammer-cac-s1"
    checkpoint = stage_checkpoints(runs[1], stages)[0]
    assert stored_check(run_path, checkpoint, max_episode_steps=SHORT) is not None
    assert stored_check(run_path, checkpoint) is None  # other settings: full episodes
    assert stored_check(run_path, checkpoint, episodes=3, max_episode_steps=SHORT) is None
    path = next((run_path / CHECKS_DIR).glob(f"intervention-{checkpoint:09d}-*"))
    path.write_text(path.read_text()[:50])
    assert stored_check(run_path, checkpoint, max_episode_steps=SHORT) is None


def test_the_aggregate_is_the_mean_rho_with_a_bootstrap_interval_over_pairs():
    result = aggregate([pair(0.8), pair(0.4, 1), pair(1.0, 2), pair(None, 3)], 5)
    assert result.mean_rho == pytest.approx(2.2 / 3)
    low, high = result.ci
    assert 0.4 <= low < result.mean_rho < high <= 1.0
    assert result.positive == 3 and len(result.with_rho) == 3
    sentence = result.sentence
    assert "over 3 (seed, stage) pairs, 3 of them positive, 1 without a rank" in sentence
    assert "(4 of 5 checks done)" in sentence
    assert sentence.endswith("the weights rank dimensions as perturbing them matters")


def test_an_interval_across_zero_is_no_evidence_and_one_pair_has_zero_width():
    mixed = aggregate([pair(0.8), pair(-0.6, 1), pair(0.2, 2), pair(-0.4, 3)], 4)
    assert mixed.ci[0] < 0 < mixed.ci[1]
    assert "no evidence" in mixed.sentence
    against = aggregate([pair(-0.8), pair(-0.4, 1)], 2)
    assert against.sentence.endswith("against their effect")
    one = aggregate([pair(0.5)], 1)
    assert one.ci == (0.5, 0.5)
    none = aggregate([], 3)
    assert none.mean_rho is None and none.ci is None
    assert none.sentence == "0 of 3 (seed, stage) checks done; no rank correlation yet"
    constant = aggregate([pair(None), pair(None, 1)], 2)
    assert constant.sentence.endswith("none has a rank correlation (constant weights or effects)")


def test_seeds_that_disagree_are_no_evidence_though_their_pairs_agree():
    """Six stages of one seed at rho 1 and two of another at -0.2: resampling pairs, the mean
    stays above 0; resampling seeds, a draw of the second seed alone gives -0.2."""
    pairs = [pair(1.0, stage) for stage in range(6)] + [pair(-0.2, s, "b") for s in range(2)]
    result = aggregate(pairs, 8)
    assert result.mean_rho == pytest.approx(5.6 / 8)
    assert result.ci[0] > 0
    assert result.seeds == 2 and result.seed_ci == (pytest.approx(-0.2), pytest.approx(1.0))
    assert "[-0.20, +1.00] with the 2 seeds resampled (seeds' range)" in result.sentence
    assert result.seed_interval == "seeds' range"
    assert result.sentence.endswith(NO_EVIDENCE)
    agreeing = aggregate([pair(0.8), pair(0.6, 1), pair(0.4, 0, "b"), pair(1.0, 1, "b")], 4)
    assert agreeing.seed_ci[0] > 0 and agreeing.sentence.endswith("as perturbing them matters")


def test_an_interval_that_touches_zero_does_not_exclude_it():
    touching = aggregate([pair(-0.8), pair(0.0, 1)], 2)
    assert touching.ci[1] == 0.0
    assert touching.sentence.endswith(NO_EVIDENCE)
    # A seed whose rhos cancel (-0.1, -0.2, 0.3) has a mean a rounding error below 0.
    cancelling = [pair(rho, s, "b") for s, rho in enumerate([-0.1, -0.2, 0.3])]
    rounded = aggregate([*(pair(-1.0, s) for s in range(8)), *cancelling], 11)
    assert rounded.ci[1] < 0 and -1e-12 < rounded.seed_ci[1] < 0
    assert rounded.sentence.endswith(NO_EVIDENCE)


def test_the_cli_checks_every_group_and_prints_the_aggregate(group):
    folder, _, _ = group
    command = [sys.executable, "-m", "cac_explain", "stage-checks", str(folder)]
    reply = subprocess.run(
        [*command, "--max-steps", str(SHORT), "--json"], capture_output=True, text=True
    )
    assert reply.returncode == 0, reply.stderr
    (result,) = json.loads(reply.stdout)
    assert result["variant"] == "cac" and result["aggregate"]["done"] == 6
    assert len(result["stages"]) == 3
    text = subprocess.run([*command, "--max-steps", str(SHORT)], capture_output=True, text=True)
    assert "(seed, stage) pairs" in text.stdout or "no rank correlation" in text.stdout
    assert "checking" not in text.stderr  # every check was stored: none ran again
    missing = subprocess.run([*command[:-1], str(folder / "nope")], capture_output=True, text=True)
    assert missing.returncode == 2 and "does not exist" in missing.stderr
