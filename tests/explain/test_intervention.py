"""The interventional check on the shipped hammer-v3 CAC run (short episodes to stay fast)."""

import json

import numpy as np
import pytest
from support.runs import shipped_run

from cac_explain.cli import main
from cac_explain.explain.intervention import (
    InterventionResult,
    intervention_check,
    spearman,
    stage_record,
)
from cac_explain.rendering import NoCheckpointError
from cac_explain.runs import open_run
from cac_explain.runs.layout import CHECKS_DIR

RUN = shipped_run("cac")
# A checkpoint mid-training (the study's checkpoints fall on causal intervals).
STEP = open_run(RUN).checkpoints[len(open_run(RUN).checkpoints) // 2][0]


@pytest.fixture(scope="module")
def result():
    return intervention_check(RUN, STEP, episodes=3, max_episode_steps=100, seed=0)


def test_effects_are_finite_with_ordered_intervals(result):
    n_actions = len(result.action_names)
    assert result.action_names == open_run(RUN).action_names and n_actions == 4
    perturbed, baseline = np.asarray(result.perturbed_returns), np.asarray(result.baseline_returns)
    assert perturbed.shape == (n_actions, 3) and baseline.shape == (3,)
    for effects, ci in ((result.return_effects, result.return_ci),
                        (result.reward_effects, result.reward_ci)):  # fmt: skip
        effects, ci = np.asarray(effects), np.asarray(ci)
        assert np.isfinite(effects).all() and np.isfinite(ci).all()
        assert (ci[:, 0] <= effects + 1e-12).all() and (effects <= ci[:, 1] + 1e-12).all()
    # Every dimension was actually perturbed, and the paired differences are the effects.
    assert (np.asarray(result.action_shift) > 0).all()
    np.testing.assert_allclose(result.return_effects, (perturbed - baseline).mean(axis=1))
    # 100 steps per episode: the change in reward per step is the change in return / 100.
    np.testing.assert_allclose(result.reward_effects, np.asarray(result.return_effects) / 100)
    assert result.settings.episodes == 3 and result.settings.max_episode_steps == 100


def test_weights_come_from_the_stage_of_the_checkpoint(result):
    record = next(r for r in open_run(RUN).records("timeline") if r["step"] == STEP)
    assert result.timeline_step == STEP and result.weights_applied is True
    np.testing.assert_array_equal(result.weights, record["weights"])
    rho, p = spearman(result.weights, np.abs(result.return_effects))
    assert result.spearman_rho == rho and result.spearman_p == p
    assert -1 <= rho <= 1 and 0 < p <= 1


def test_the_record_is_json_and_reads_back_as_the_result(result):
    record = json.loads(json.dumps(result.to_record()))
    assert record["step"] == STEP and record["seconds"] > 0
    assert InterventionResult.model_validate(record) == result


def result_with(**changes):
    """A shipped check with some of its fields replaced, validated as a new result."""
    path = next(iter(sorted((RUN / CHECKS_DIR).glob("intervention-*.json"))))
    return InterventionResult.model_validate({**json.loads(path.read_text()), **changes})


def test_a_number_that_is_not_finite_is_null_and_reads_back():
    diverged = result_with(spearman_rho=float("nan"), baseline_returns=[float("inf"), 1.0])
    assert diverged.spearman_rho is None and diverged.baseline_returns == [None, 1.0]
    record = json.loads(diverged.model_dump_json())
    assert record["spearman_rho"] is None and record["baseline_returns"] == [None, 1.0]
    assert InterventionResult.model_validate(record) == diverged


def test_the_shipped_checks_read_unchanged():
    paths = sorted(RUN.parent.glob(f"*/{CHECKS_DIR}/intervention-*.json"))
    assert len(paths) >= 6
    for path in paths:
        record = json.loads(path.read_text())
        assert InterventionResult.model_validate(record).to_record() == record, path.name


def test_zero_noise_gives_exactly_zero_effects():
    zero = intervention_check(RUN, STEP, episodes=2, max_episode_steps=60, noise_scale=0.0)
    np.testing.assert_array_equal(zero.return_effects, np.zeros(4))
    np.testing.assert_array_equal(zero.reward_effects, np.zeros(4))
    np.testing.assert_array_equal(zero.return_ci, np.zeros((4, 2)))
    np.testing.assert_array_equal(zero.action_shift, np.zeros(4))
    assert zero.spearman_rho is None  # |effects| all 0: no ranking


def test_same_seed_same_result_other_seed_other_noise():
    def run(seed):
        record = intervention_check(RUN, STEP, episodes=2, max_episode_steps=40, seed=seed)
        return {k: v for k, v in record.to_record().items() if k != "seconds"}

    first, again, other = run(1), run(1), run(2)
    assert first == again
    assert other["baseline_returns"] == first["baseline_returns"]  # same reset seeds
    assert other["perturbed_returns"] != first["perturbed_returns"]


def test_bad_step_lists_the_available_checkpoints(capsys):
    from cac_explain import open_run

    steps = [step for step, _ in open_run(RUN).checkpoints]  # whatever run is shipped
    with pytest.raises(NoCheckpointError, match=rf"no checkpoint at step 12345.*{steps[0]}"):
        intervention_check(RUN, 12_345, episodes=1, max_episode_steps=5)
    assert main(["intervene", str(RUN), "--step", "12345"]) == 2
    error = capsys.readouterr().err
    assert "12345" in error and str(steps[1]) in error and str(steps[-1]) in error


def test_bad_settings_are_clear_errors():
    with pytest.raises(ValueError, match="episodes"):
        intervention_check(RUN, STEP, episodes=0)
    with pytest.raises(ValueError, match="noise_scale"):
        intervention_check(RUN, STEP, noise_scale=-1.0)


def test_cli_prints_a_table_and_json(capsys):
    args = ["intervene", str(RUN), "--step", str(STEP), "--episodes", "2", "--max-steps", "20"]
    assert main(args) == 0
    table = capsys.readouterr().out
    for name in open_run(RUN).action_names:
        assert name in table
    assert "Spearman rho" in table and "95% CI" in table
    assert main([*args, "--json"]) == 0
    record = json.loads(capsys.readouterr().out)
    assert record["step"] == STEP and len(record["return_effects"]) == 4


def test_stage_record_is_the_nearest_not_after():
    records = [{"step": 5000, "weights": [1]}, {"step": 10000, "weights": [2]}]
    assert stage_record(records, 9999) == (5000, records[0])
    assert stage_record(records, 10000) == (10000, records[1])
    assert stage_record(records, 4999) == (None, None)


def test_spearman_exact_permutation_p_value():
    assert spearman([1, 2, 3, 4], [10, 20, 30, 40]) == (pytest.approx(1.0), pytest.approx(1 / 12))
    rho, p = spearman([1, 2, 3, 4], [2, 1, 4, 3])
    assert rho == pytest.approx(0.6) and p == pytest.approx(10 / 24)
    assert spearman([1, 1, 1], [1, 2, 3]) == (None, None)
