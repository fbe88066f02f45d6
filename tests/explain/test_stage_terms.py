"""A stage's sentence names the reward term whose coefficient moved with a dimension's weight, on
runs with planted term fits whose answer is known, and claims nothing the fits' noise allows."""

import json

import numpy as np
import pytest
from planted_timelines import save_posthoc_term_fit, write_staged_run

from cac_explain import open_run
from cac_explain.explain import detect_stages

# Per stage (grasp, move, hammer: the planted weights' three stages) the coefficients of each
# action (end-effector dx, dy, dz, gripper effort): grasp_reward follows the gripper's weight,
# in_place_reward the end-effector's, and each leaves the other's dimension at 0.
GRASP = np.array([[0, 0, 0, 0.5], [0, 0, 0, -0.2], [0, 0, 0, 0.6]])
IN_PLACE = np.array([[0, 0, -0.3, 0], [0.4, 0, -0.3, 0], [-0.1, 0, -0.3, 0]])
TERMS = {"grasp_reward": GRASP, "in_place_reward": IN_PLACE}
SWAPPED = {"grasp_reward": IN_PLACE, "in_place_reward": GRASP}


def verdicts(stage):
    return {(c.dimension, c.term): c.verdict for c in stage.term_changes}


def test_the_term_whose_coefficient_moved_with_the_weight_is_named(tmp_path):
    stages = detect_stages(
        write_staged_run(tmp_path / "run", interval_sd=0.01, term_coefficients=TERMS)
    )
    grasp, move, hammer = stages
    assert grasp.sentence.startswith(
        "0-40k steps: gripper effort up 1.0 -> 1.7 (±0.01), with grasp_reward's coefficient"
        " 0.00 -> 0.50 (±0.01), in_place_reward's within noise; end-effector dz down 1.0 -> 0.69"
        " (±0.01), with in_place_reward's coefficient 0.00 -> -0.30 (±0.01), grasp_reward's"
        " within noise while "
    )
    assert verdicts(move) == {
        ("gripper effort", "grasp_reward"): "with",
        ("gripper effort", "in_place_reward"): "within noise",
        ("end-effector dx", "in_place_reward"): "with",
        ("end-effector dx", "grasp_reward"): "within noise",
    }
    assert "end-effector dx down 1.3 -> 0.7 (±0.01), with in_place_reward's" in hammer.sentence
    change = next(
        c for c in hammer.term_changes if c.term == "grasp_reward" and c.verdict == "with"
    )
    assert change.dimension == "gripper effort" and change.source == "training"
    assert (change.before, change.after) == pytest.approx((-0.2, 0.6), abs=0.01)
    assert change.fits == (14, 10)
    # 90% over the stage's 4 tests, Bonferroni: z = 2.24; each mean's se is 0.01 / sqrt(n).
    assert change.half_width == pytest.approx(
        2.2414 * np.hypot(0.01 / 14**0.5, 0.01 / 10**0.5), rel=1e-3
    )
    # The first stage is compared with 0, the coefficients of the uniform weights it starts from.
    assert {c.fits[0] for c in grasp.term_changes} == {0}
    assert json.loads(json.dumps(grasp.to_record()))["term_changes"][0]["verdict"] == "with"


def test_swapping_the_terms_swaps_the_named_term(tmp_path):
    planted = detect_stages(
        write_staged_run(tmp_path / "planted", interval_sd=0.01, term_coefficients=TERMS)
    )
    swapped = detect_stages(
        write_staged_run(tmp_path / "swapped", interval_sd=0.01, term_coefficients=SWAPPED)
    )
    for ours, theirs in zip(planted, swapped, strict=True):
        named = {dim: term for (dim, term), v in verdicts(ours).items() if v == "with"}
        named_swapped = {dim: term for (dim, term), v in verdicts(theirs).items() if v == "with"}
        other = {"grasp_reward": "in_place_reward", "in_place_reward": "grasp_reward"}
        assert named_swapped == {dim: other[term] for dim, term in named.items()}
        assert len(named) == 2
    assert "gripper effort up 1.0 -> 1.7 (±0.01), with in_place_reward's" in swapped[0].sentence


def test_a_run_without_terms_keeps_its_sentence(tmp_path):
    plain = detect_stages(write_staged_run(tmp_path / "plain", interval_sd=0.01))
    with_terms = detect_stages(
        write_staged_run(tmp_path / "terms", interval_sd=0.01, term_coefficients=TERMS)
    )
    assert plain[0].sentence.startswith(
        "0-40k steps: gripper effort up 1.0 -> 1.7 (±0.01), end-effector dz down 1.0 -> 0.69"
        " (±0.01) while evaluation success"
    )
    for without, terms in zip(plain, with_terms, strict=True):
        assert without.term_changes == []
        # The same weights and progress; only the terms' clauses are added.
        weights, rest = without.sentence.split(" while ", 1)
        assert terms.sentence.endswith(rest)
        for part in weights.split(", "):
            assert part.split(": ")[-1] in terms.sentence


def test_a_change_within_the_noise_is_not_said_to_move_and_the_other_way_is_said(tmp_path):
    """A term whose gripper coefficient moves 0.02 in fits of sd 0.05 moved within noise; one
    that falls clearly while the gripper's weight rises went the other way."""
    quiet = np.array([[0, 0, 0, 0.30], [0, 0, 0, 0.32], [0, 0, 0, 0.30]])
    falling = np.array([[0, 0, 0, 0.5], [0, 0, 0, 0.9], [0, 0, 0, 0.2]])
    path = write_staged_run(tmp_path / "run", interval_sd=0.01, term_sd=0.05,
                            term_coefficients={"quiet": quiet, "falling": falling})  # fmt: skip
    hammer = detect_stages(path)[2]
    assert verdicts(hammer)[("gripper effort", "quiet")] == "within noise"
    assert verdicts(hammer)[("gripper effort", "falling")] == "against"
    assert (
        "gripper effort up 0.62 -> 1.8 (±0.01), no term's coefficient moved with it beyond noise,"
        " falling's went the other way 0.90 -> 0.22 (±0.05);"
    ) in hammer.sentence
    assert "quiet" not in hammer.sentence


def test_fits_without_intervals_are_not_tested_and_not_said(tmp_path):
    path = write_staged_run(tmp_path / "run", interval_sd=0.01, term_coefficients=TERMS)
    records = [json.loads(line) for line in (path / "timeline.jsonl").read_text().splitlines()]
    for record in records:
        for fit in record["terms"].values():
            for bound in ("_lo", "_hi"):
                fit[f"action_coefficients{bound}"] = None
    (path / "timeline.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))
    plain = detect_stages(write_staged_run(tmp_path / "plain", interval_sd=0.01))
    stages = detect_stages(path)
    assert [s.sentence for s in stages] == [s.sentence for s in plain]
    assert {c.verdict for s in stages for c in s.term_changes} == {"untested"}
    assert all(c.half_width is None for s in stages for c in s.term_changes)


def test_post_hoc_fits_speak_where_the_run_has_no_training_fits(tmp_path):
    """Checkpoints fitted post hoc in the last two stages: the hammer stage's gripper is said
    with grasp_reward's post hoc coefficient; the first stage, without fits, says no term."""
    path = write_staged_run(tmp_path / "run", interval_sd=0.01)
    for step, stage in ((80_000, 1), (100_000, 1), (130_000, 2), (150_000, 2)):
        save_posthoc_term_fit(path, step, {term: rows[stage] for term, rows in TERMS.items()})
    grasp, move, hammer = detect_stages(path)
    assert grasp.term_changes == [] and move.term_changes == []  # nothing to compare before
    assert {c.source for c in hammer.term_changes} == {"post hoc"}
    assert hammer.sentence.startswith(
        "110k-160k steps: gripper effort up 0.62 -> 1.8 (±0.01), with grasp_reward's post hoc"
        " coefficient -0.20 -> 0.61 (±0.02), in_place_reward's within noise;"
    )
    assert all(c.fits == (2, 2) for c in hammer.term_changes)


def test_training_fits_speak_before_post_hoc_ones(tmp_path):
    path = write_staged_run(tmp_path / "run", interval_sd=0.01, term_coefficients=TERMS)
    # Post hoc fits that say the opposite of training's: not what the sentence reads.
    for step in (80_000, 100_000, 130_000, 150_000):
        save_posthoc_term_fit(path, step, {term: rows[0] for term, rows in SWAPPED.items()})
    assert set(open_run(path).term_weights["source"]) == {"training", "post hoc"}
    hammer = detect_stages(path)[2]
    assert {c.source for c in hammer.term_changes} == {"training"}
    assert "with grasp_reward's coefficient -0.20 -> 0.60" in hammer.sentence
