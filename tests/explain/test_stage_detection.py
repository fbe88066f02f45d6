"""Stage detection finds planted change points and says what happened in each stage."""

import json
import time

import numpy as np
import pydantic
import pytest
from planted_timelines import INTERVAL, write_staged_run
from support.runs import RunBuilder, create_run

from cac_explain import open_run
from cac_explain.explain import Stage, describe_stages, detect_stages, find_change_points
from cac_explain.explain.changepoints import EXACT_ROWS, noise_scale
from cac_explain.explain.stages import significant_boundaries


def piecewise(means, lengths, noise, seed=0):
    rng = np.random.default_rng(seed)
    rows = np.vstack([np.tile(m, (n, 1)) for m, n in zip(means, lengths, strict=True)])
    return rows + rng.normal(0.0, noise, rows.shape)


@pytest.mark.parametrize("seed", range(5))
def test_planted_change_points_are_found_exactly(seed):
    means = np.array([[1.5, 0.8, 0.9, 0.8], [0.7, 1.3, 1.2, 0.8], [1.2, 0.7, 0.6, 1.5]])
    values = piecewise(means, [25, 40, 30], noise=0.1, seed=seed)
    assert find_change_points(values) == [25, 65]


def test_a_change_in_one_dimension_alone_is_found():
    means = np.array([[1.0, 1.0, 1.0, 1.0], [1.0, 1.0, 1.0, 1.4]])
    assert find_change_points(piecewise(means, [30, 30], noise=0.08)) == [30]


@pytest.mark.parametrize("seed", range(5))
def test_stationary_noise_has_no_change_point(seed):
    values = np.random.default_rng(seed).normal(1.0, 0.1, (120, 4))
    assert find_change_points(values) == []


def test_noise_free_steps_and_short_series():
    means = np.array([[1.5, 0.5], [0.5, 1.5], [1.0, 1.0]])
    assert find_change_points(piecewise(means, [5, 5, 5], noise=0.0)) == [5, 10]
    assert find_change_points(np.ones((3, 2))) == []
    assert find_change_points(np.ones((0, 2))) == []


def test_tiny_but_clear_shifts_are_no_stage():
    # As in real early training: exactly uniform weights, then a wobble of 0.02.
    wobble = np.array([0.02, -0.02, 0.0, 0.0])
    values = np.vstack([np.ones((5, 4)), np.ones((5, 4)) + wobble])
    assert find_change_points(values) == [5]
    assert find_change_points(values, min_shift=0.05) == []
    means = np.array([[1.0, 1.0], [1.3, 0.7]])
    assert find_change_points(piecewise(means, [10, 10], noise=0.0), min_shift=0.05) == [10]


def test_min_size_and_max_segments_bound_the_split():
    means = np.array([[1.5, 0.5], [0.5, 1.5]] * 4)
    values = piecewise(means, [6] * 8, noise=0.02)
    assert len(find_change_points(values, max_segments=3)) == 2
    assert all(np.diff([0, *find_change_points(values, min_size=10), 48]) >= 10)


@pytest.mark.parametrize("seed", range(3))
def test_long_timelines_get_the_exact_search_answer(seed):
    # Past EXACT_ROWS the search runs on a grid and refines; it must land where the exact search
    # does, at the planted change points, with the stage detector's min_size as well.
    rng = np.random.default_rng(seed)
    means = rng.uniform(0.6, 1.6, (4, 4))
    lengths = [300, 900, 500, 700]
    assert sum(lengths) > EXACT_ROWS
    values = piecewise(means, lengths, noise=0.15, seed=seed)
    for min_size in (2, sum(lengths) // 20):
        exact = find_change_points(values, min_size=min_size, exact=True)
        assert find_change_points(values, min_size=min_size) == exact == [300, 1200, 1700]


def test_ten_thousand_rows_are_split_fast_and_right():
    # The exhaustive search took 10-20 s and 5 GB here.
    means = np.array([[1.5, 0.8, 0.9, 0.8], [0.7, 1.3, 1.2, 0.8], [1.2, 0.7, 0.6, 1.5]])
    values = piecewise(means, [2500, 5000, 2500], noise=0.1)
    started = time.perf_counter()
    assert find_change_points(values, min_size=500, min_shift=0.05) == [2500, 7500]
    assert time.perf_counter() - started < 2.0
    noise_free = piecewise(means[:2], [4000, 6000], noise=0.0)  # ties everywhere off the jump
    assert find_change_points(noise_free) == [4000]
    assert find_change_points(np.random.default_rng(0).normal(1.0, 0.1, (10_000, 4))) == []


def test_hammer_like_run_has_three_stages_with_the_right_story(tmp_path):
    run = open_run(write_staged_run(tmp_path / "run"))
    stages = detect_stages(run)
    assert [(s.start_step, s.end_step) for s in stages] == [
        (0, 8 * INTERVAL),
        (8 * INTERVAL, 22 * INTERVAL),
        (22 * INTERVAL, 32 * INTERVAL),
    ]
    grasp, move, hammer = stages
    assert grasp.dominant == ["gripper effort"]
    assert set(move.dominant) == {"end-effector dx", "end-effector dy"}
    assert hammer.dominant[0] == "gripper effort"
    before, after = move.changes["gripper effort"]
    assert before == pytest.approx(grasp.mean_weights["gripper effort"])
    assert after == pytest.approx(move.mean_weights["gripper effort"])
    assert before > 1.5 and after < 0.8
    # The first stage is compared with the uniform weights the agent starts from.
    assert grasp.changes["gripper effort"][0] == pytest.approx(1.0, abs=0.02)
    assert set(grasp.progress) == {
        "success_rate",
        "reward_components[grasp_success]",
        "reward_components[near_object]",
        "mean_return",
    }
    assert hammer.progress["success_rate"][1] == pytest.approx(1.0)
    assert move.progress["success_rate"][0] == pytest.approx(grasp.progress["success_rate"][1])


def test_sentences_name_the_moves_and_the_progress(tmp_path):
    sentences = describe_stages(write_staged_run(tmp_path / "run"))
    assert len(sentences) == 3
    assert sentences[0].startswith("0-40k steps: gripper effort up 1.0 -> 1.7")
    # The stage's four evaluations (intervals i = 1, 3, 5, 7 of 31): success (i/31)^2 is 0.001,
    # 0.009, 0.026, 0.051; the grasp term min(1, 2i/31) is 0.06, 0.19, 0.32, 0.45, mean 0.26.
    progress = (
        "while evaluation success (deterministic policy) averaged 0.02 over 4 evaluations"
        " and grasp success (reward term) averaged 0.26 (0.06 at the first evaluation)"
    )
    assert progress in sentences[0]
    assert sentences[1].startswith("40k-110k steps: gripper effort down 1.7 -> 0.6")
    assert "near object" not in " ".join(sentences)  # it never moved
    assert sentences[2].startswith(
        "110k-160k steps: gripper effort up 0.62 -> 1.8, end-effector dx down"
    )
    # The grasp term is 1 at i = 23..31, and 0.58, 0.71, 0.84, 0.97, 1, 1, 1 at i = 9..21.
    assert sentences[2].endswith(
        "while evaluation success (deterministic policy) averaged 0.77 over 5 evaluations"
        " (0.25 in the stage before)"
        " and grasp success (reward term) averaged 1.0 (0.87 in the stage before)"
    )


def test_the_return_speaks_where_no_reward_term_moved(tmp_path):
    path = write_staged_run(tmp_path / "run")
    for line in (path / "eval.jsonl").read_text().splitlines():
        assert "reward_components" in json.loads(line)
    flat = [
        {k: v for k, v in json.loads(line).items() if k != "reward_components"}
        for line in (path / "eval.jsonl").read_text().splitlines()
    ]
    (path / "eval.jsonl").write_text("".join(json.dumps(r) + "\n" for r in flat))
    last = describe_stages(path)[2]
    # 100 + 4000 (i/31)^2 at i = 23..31 (odd): mean 3167.6; at i = 9..21: mean 1103.1.
    assert last.endswith("and return averaged 3168 (1103 in the stage before)"), last


def test_sentences_say_what_the_weights_did_not_do(tmp_path):
    """SAC's recorded weights are said to be unapplied; a shift no interval tested says so."""
    sac = describe_stages(write_staged_run(tmp_path / "sac", applied=False, interval_sd=0.01))
    assert all("steps (weights recorded, not applied): " in sentence for sentence in sac)
    cac = describe_stages(write_staged_run(tmp_path / "cac", applied=True, interval_sd=0.01))
    assert not any("not applied" in s or "untested" in s for s in cac)
    untested = describe_stages(write_staged_run(tmp_path / "plain"))
    assert "(untested against noise: the run recorded no intervals) while" in untested[1]


def test_success_is_counted_over_the_whole_stage_not_read_at_its_ends(tmp_path):
    """A stage that fails for five evaluations and succeeds at its last (one repeated episode,
    as a fixed task configuration evaluates) did not see success rise from 0 to 1: it averaged
    0.17 over six evaluations. Training episodes are counted from each record's running
    episode counter and its mean success over the episodes that ended since the record before."""
    names = {"action_names": ["a", "b"], "observation_names": []}
    with RunBuilder(tmp_path / "run", config={"causal_interval": 5000}, **names) as run:
        for i, weights in enumerate(np.repeat([[1.3, 0.7], [0.7, 1.3]], 6, axis=0)):
            step = (i + 1) * 5000
            run.interval(step, weights)
            hit = float(i in (5, 11))
            run.evaluation(
                step,
                mean_return=1.0,
                success_rate=hit,
                reward_components={"grasp_success": hit},
            )
            # Four episodes end per record, one or none of them a success.
            run.train(step, episodes=4 * (i + 1), episode_success=0.25 * (i % 3 == 0))
        run.train(61_000, episodes=48)  # no episode ended since: counts nothing
    first, second = detect_stages(tmp_path / "run")
    assert first.evaluation_success == pytest.approx((1 / 6, 6))
    assert first.training_success == (2, 24) and second.training_success == (2, 24)
    assert first.progress["success_rate"] == (0.0, 1.0)  # what the sentence no longer says
    assert first.sentence.endswith(
        "while evaluation success (deterministic policy) averaged 0.17 over 6 evaluations,"
        " 2 of 24 training episodes succeeded"
        " and grasp success (reward term) averaged 0.17 (0.0 at the first evaluation)"
    )
    # The same rate as the stage before: success is said to average it, the grasp term not at all.
    assert "(0.17 in the stage before)" in second.sentence and "grasp" not in second.sentence
    assert "rose" not in first.sentence + second.sentence


def test_a_stage_counts_the_post_hoc_episodes_of_its_checkpoints(tmp_path):
    """The post hoc evaluations (`cac-explain evaluate`) of the checkpoints inside a stage are
    counted in it and said in its sentence, each protocol by its name."""
    from cac_explain.runs.posthoc import POSTHOC_VERSION, save_evaluation

    names = {"action_names": ["a", "b"], "observation_names": []}
    with RunBuilder(tmp_path / "run", config={"causal_interval": 5000}, **names) as run:
        for i, weights in enumerate(np.repeat([[1.3, 0.7], [0.7, 1.3]], 6, axis=0)):
            run.interval((i + 1) * 5000, weights)
    planted = {  # checkpoint -> protocol -> successes of four episodes
        10_000: {"stochastic": [1, 0, 0, 0], "held-out": [0, 0, 0, 0]},
        30_000: {"stochastic": [1, 1, 0, 0]},
        50_000: {"stochastic": [1, 1, 1, 1], "held-out": [1, 0, 0, 0]},
    }
    for step, protocols in planted.items():
        for protocol, outcomes in protocols.items():
            rows = [{"episode": k, "seed": k, "success": bool(hit), "return": 1.0, "length": 1}
                    for k, hit in enumerate(outcomes)]  # fmt: skip
            save_evaluation(tmp_path / "run", {
                "version": POSTHOC_VERSION, "protocol": protocol, "step": step,
                "settings": {"episodes": 4, "seed": 0}, "episodes": rows,
            })  # fmt: skip
    first, second = detect_stages(tmp_path / "run")
    assert first.posthoc_success == {"stochastic": (3, 8), "held-out": (0, 4)}
    assert second.posthoc_success == {"stochastic": (4, 4), "held-out": (1, 4)}
    assert first.sentence.endswith(
        "post hoc the stochastic policy succeeded in 3 of 8 episodes and the deterministic"
        " policy in 0 of 4 on held-out configurations"
    )


def test_a_stage_record_is_plain_json(tmp_path):
    stage = detect_stages(write_staged_run(tmp_path / "run"))[0]
    assert isinstance(stage, Stage)
    decoded = json.loads(json.dumps(stage.to_record()))
    assert decoded["changes"]["gripper effort"] == list(stage.changes["gripper effort"])
    assert set(decoded) == {
        "index", "start_step", "end_step", "mean_weights", "changes", "dominant", "progress",
        "sentence", "change_uncertainty", "evaluation_success", "training_success",
        "posthoc_success", "term_changes",
    }  # fmt: skip
    with pytest.raises(pydantic.ValidationError, match="frozen"):
        stage.start_step = 1


def test_run_without_evaluations_or_timeline(tmp_path):
    sentences = describe_stages(write_staged_run(tmp_path / "run", with_eval=False))
    assert len(sentences) == 3 and "while" not in sentences[0]
    create_run(tmp_path / "empty", task_id="t", observation_names=[]).close()
    assert detect_stages(tmp_path / "empty") == []


def test_uniform_weights_are_one_steady_stage(tmp_path):
    path = write_staged_run(tmp_path / "sac", np.ones((1, 4)), [12], noise=0.0, with_eval=False)
    (stage,) = detect_stages(path)
    assert stage.dominant == []
    assert stage.sentence == "0-60k steps: weights steady"


SMALL_JUMP = np.array([[1.0, 1.0, 1.0, 1.0], [1.08, 0.98, 0.96, 0.98]])


def test_a_boundary_sampling_noise_explains_is_no_stage(tmp_path):
    """A 0.08 move over 12 quiet intervals is a stage to the first-difference noise estimate; the
    causal steps' own intervals (sd 0.3 each) say chance allows it, so it is merged away."""
    kwargs = {"stage_lengths": (12, 12), "noise": 0.004, "with_eval": False}
    plain = write_staged_run(tmp_path / "plain", SMALL_JUMP, **kwargs)
    assert len(detect_stages(plain)) == 2
    noisy = write_staged_run(tmp_path / "noisy", SMALL_JUMP, interval_sd=0.3, **kwargs)
    assert len(detect_stages(noisy)) == 1
    precise = write_staged_run(tmp_path / "precise", SMALL_JUMP, interval_sd=0.01, **kwargs)
    stages = detect_stages(precise)
    assert len(stages) == 2
    # The sentence gives the change with its uncertainty: 1.645 sqrt(0.01^2/12 * 2) = 0.0067.
    assert "end-effector dx up 1.0 -> 1.08 (±0.01)" in stages[1].sentence
    assert stages[1].change_uncertainty["end-effector dx"] == pytest.approx(
        1.6448536 * np.sqrt(2 * 0.01**2 / 12), rel=1e-6
    )


def test_significant_boundaries_merges_the_weakest_first():
    rng = np.random.default_rng(0)
    weights = np.vstack([np.full((10, 2), 1.0), np.full((10, 2), 1.02), np.full((10, 2), 1.5)])
    weights += rng.normal(0, 0.001, weights.shape)
    sd = np.full(weights.shape, 0.05)
    assert significant_boundaries(weights, sd, [10, 20]) == [20]
    assert significant_boundaries(weights, np.full(weights.shape, 0.001), [10, 20]) == [10, 20]
    # Intervals without a recorded interval cannot be tested: their boundary stays.
    assert significant_boundaries(weights, np.full(weights.shape, np.nan), [10, 20]) == [10, 20]


@pytest.mark.parametrize("seed", range(6))
def test_exact_segmentation_equals_ruptures_dynamic_programming(seed):
    """ruptures' Dynp (least squares, every row a candidate) finds the same change points as
    our exact search for the number of segments ours chooses."""
    ruptures = pytest.importorskip("ruptures")
    rng = np.random.default_rng(seed)
    lengths = rng.integers(6, 30, size=rng.integers(2, 5))
    levels = rng.normal(1.0, 0.3, size=(len(lengths), 3))
    values = np.vstack([np.tile(level, (n, 1)) for level, n in zip(levels, lengths, strict=True)])
    values += rng.normal(0, 0.05, values.shape)
    ours = find_change_points(values, min_size=3, exact=True)
    assert ours, "the planted series should have change points"
    scaled = (values - values.mean(axis=0)) / noise_scale(values)
    theirs = ruptures.Dynp(model="l2", min_size=3, jump=1).fit(scaled).predict(n_bkps=len(ours))
    assert ours == theirs[:-1]


def test_no_shipped_stage_says_its_uncertainty_is_zero():
    """A weight's uncertainty below 0.005 read "(±0.00)", as if there were none: it is given to
    two significant digits instead, so a nonzero one never reads as zero."""
    import re

    from support.runs import SHIPPED_STUDY

    from cac_explain import open_run
    from cac_explain.explain import detect_stages

    said = [
        float(found)
        for path in sorted(SHIPPED_STUDY.glob("hammer-v3-*"))
        for stage in detect_stages(open_run(path))
        for found in re.findall(r"\(±([0-9.]+)\)", stage.sentence)
    ]
    assert said and min(said) > 0, said
    assert any(value < 0.005 for value in said)  # the study has such small ones to say
