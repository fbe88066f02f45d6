"""compare_runs on real run directories: grouping, curves with bands, scores, compute time."""

import numpy as np
import pytest
from compare_sample_runs import write_run
from support.runs import RunBuilder

from cac_explain.compare import ComparisonError, compare_runs, variant_labels
from cac_explain.runs import open_run


@pytest.fixture
def two_tasks(tmp_path):
    """CAC beats SAC on reach (2 seeds each) and they tie on push (1 seed each)."""
    write_run(tmp_path, "reach-cac-0", successes=[0.0, 0.5, 1.0, 1.0])
    write_run(tmp_path, "reach-cac-1", seed=1, successes=[0.0, 0.5, 0.5, 0.5])
    write_run(tmp_path, "reach-sac-0", algo="sac", successes=[0.0, 0.0, 0.0, 0.5])
    write_run(tmp_path, "reach-sac-1", algo="sac", seed=1, successes=[0.0, 0.0, 0.0, 0.0])
    write_run(tmp_path, "push-cac-0", task_id="metaworld/push-v3", successes=[0, 0, 0, 1.0])
    write_run(tmp_path, "push-sac-0", task_id="metaworld/push-v3", algo="sac",
              successes=[0, 0, 0, 1.0])  # fmt: skip
    return tmp_path


def test_curves_average_seeds_with_the_seeds_range_as_band(two_tasks):
    comparison = compare_runs([two_tasks], reps=500)
    assert comparison.tasks == ["metaworld/push-v3", "metaworld/reach-v3"]
    assert comparison.variants == ["cac", "sac"]
    curve = comparison.curves.query(
        "task_id == 'metaworld/reach-v3' and variant == 'cac' and metric == 'success_rate'"
    )
    assert curve["step"].tolist() == [1000, 2000, 3000, 4000]
    np.testing.assert_allclose(curve["mean"], [0.0, 0.5, 0.75, 0.75])
    assert (curve["n_seeds"] == 2).all()
    # Two seeds, far below MIN_SEEDS_FOR_CI: the band is their range, and is named so.
    assert (curve["interval"] == "seeds' range").all()
    last = curve.iloc[-1]
    assert last["low"] == pytest.approx(0.5) and last["high"] == pytest.approx(1.0)
    one_seed = comparison.curves.query("task_id == 'metaworld/push-v3' and variant == 'sac'")
    assert (one_seed["low"] == one_seed["mean"]).all() and (
        one_seed["high"] == one_seed["mean"]
    ).all()


def test_final_scores_and_aggregates(two_tasks):
    comparison = compare_runs([two_tasks], reps=500)
    assert comparison.score_metric == "success_rate" and comparison.budget_steps == {
        "metaworld/push-v3": 4000,
        "metaworld/reach-v3": 4000,
    }
    scores = comparison.runs.set_index("run")
    assert scores.loc["reach-cac-0", "score"] == 1.0  # only the last eval is in the final 10%
    aggregates = comparison.aggregates.set_index(["variant", "metric"])
    assert aggregates.loc[("cac", "Mean"), "estimate"] == pytest.approx((0.75 + 1.0) / 2)
    assert aggregates.loc[("sac", "Mean"), "estimate"] == pytest.approx((0.25 + 1.0) / 2)
    assert aggregates.loc[("cac", "Optimality Gap"), "estimate"] == pytest.approx(1 - 2.5 / 3)
    assert (aggregates["low"] <= aggregates["estimate"]).all()
    assert (aggregates["estimate"] <= aggregates["high"]).all()
    # Below MIN_SEEDS_FOR_CI seeds the interval is the range over resamples: the metric of each
    # task's lowest runs (reach 0.5, push 1.0) and of its highest (1.0, 1.0).
    assert (aggregates["interval"] == "seeds' range").all()
    assert aggregates.loc[("cac", "Mean"), "low"] == pytest.approx(0.75)
    assert aggregates.loc[("cac", "Mean"), "high"] == pytest.approx(1.0)
    assert aggregates.loc[("cac", "Optimality Gap"), "low"] == pytest.approx(0.0)
    pairs = comparison.improvement.set_index(["variant_x", "variant_y"])
    assert (pairs["low"] <= pairs["probability"]).all()
    assert (pairs["probability"] <= pairs["high"]).all()
    assert pairs["interval"].str.contains("under-covers").all()
    improvement = pairs["probability"]
    # reach: CAC {1, .5} vs SAC {.5, 0}: 3 wins, 1 tie of 4 pairs; push: a tie.
    assert improvement[("cac", "sac")] == pytest.approx(((3 + 0.5) / 4 + 0.5) / 2)
    assert improvement[("cac", "sac")] + improvement[("sac", "cac")] == pytest.approx(1.0)


def test_the_budget_is_the_shortest_run_unless_given(two_tasks):
    write_run(two_tasks, "reach-td3-0", algo="td3", successes=[1.0, 1.0])
    comparison = compare_runs([two_tasks], reps=100)
    # Per task: reach's shortest run (td3) ends at 2000; push keeps its own 4000.
    assert comparison.budget_steps == {"metaworld/push-v3": 4000, "metaworld/reach-v3": 2000}
    fixed = compare_runs([two_tasks], reps=100, at_step=3000).budget_steps
    assert set(fixed.values()) == {3000}
    td3 = comparison.runs.query("variant == 'td3'")
    assert td3["score"].tolist() == [1.0]
    # td3 ran reach only: the aggregates keep the one task every variant has, and say so.
    assert set(comparison.aggregates["n_tasks"]) == {1}
    assert any("left out: metaworld/push-v3" in w for w in comparison.warnings)


def test_ablation_runs_are_labelled_by_what_differs(tmp_path):
    for method in ("directlingam", "dagma"):
        for seed in (0, 1):
            write_run(tmp_path, f"{method}-{seed}", seed=seed, successes=[0.5],
                      config={"causal_method": method})  # fmt: skip
    write_run(tmp_path, "sac", algo="sac", successes=[0.5], config={"causal_method": "lingam"})
    runs = [open_run(path) for path in sorted(tmp_path.iterdir())]
    labels = variant_labels(runs)
    assert sorted(set(labels)) == [
        "cac (causal_method=dagma)", "cac (causal_method=directlingam)", "sac",
    ]  # fmt: skip
    comparison = compare_runs([tmp_path], reps=50)
    assert len(comparison.variants) == 3


def test_runs_of_different_presets_are_named_by_the_preset(tmp_path):
    """A backbone A/B: the presets differ in many fields; the label names the preset, plus what
    differs among one preset's runs."""
    fast = {"preset": "fast", "agent": {"hidden_sizes": [256, 256, 256], "initial_alpha": 1.0}}
    old = {
        "preset": "pytorch-sac-fast",
        "agent": {"hidden_sizes": [256, 256], "initial_alpha": 0.1},
    }
    for seed in (0, 1):
        write_run(tmp_path, f"fast-{seed}", seed=seed, successes=[0.5], config=fast)
        write_run(tmp_path, f"old-{seed}", seed=seed, successes=[0.5], config=old)
    write_run(tmp_path, "fast-i1000", successes=[0.5], config={**fast, "causal_interval": 1000})
    labels = dict(zip(sorted(p.name for p in tmp_path.iterdir()),
                      variant_labels([open_run(p) for p in sorted(tmp_path.iterdir())]),
                      strict=True))  # fmt: skip
    assert labels["fast-0"] == labels["fast-1"] == "cac (fast, causal_interval=5000)"
    assert labels["fast-i1000"] == "cac (fast, causal_interval=1000)"
    assert labels["old-0"] == labels["old-1"] == "cac (pytorch-sac-fast)"


def test_returns_are_normalised_by_a_fixed_reference_or_not_at_all(tmp_path):
    write_run(tmp_path, "a", task_id="gym/Hopper-v5", returns=[100.0, 300.0])
    write_run(tmp_path, "b", task_id="gym/Hopper-v5", algo="sac", returns=[100.0, 200.0])
    write_run(tmp_path, "c", task_id="dmc/cheetah-run", returns=[5.0, 500.0])
    write_run(tmp_path, "d", task_id="dmc/cheetah-run", algo="sac", returns=[1.0, 250.0])
    comparison = compare_runs([tmp_path], reps=50)
    assert comparison.score_metric == "return"
    scores = dict(zip(comparison.runs["run"], comparison.runs["score"], strict=True))
    # DeepMind Control: an episode of 1000 steps returns 0 to 1000. Hopper has no fixed scale,
    # and min-max over the compared runs would make the better of them 1 by construction.
    assert scores["c"] == pytest.approx(0.5) and scores["d"] == pytest.approx(0.25)
    assert np.isnan(scores["a"]) and np.isnan(scores["b"])
    assert set(comparison.aggregates["n_tasks"]) == {1}
    assert any("no normalised-return score" in w and "gym/Hopper-v5" in w
               for w in comparison.warnings)  # fmt: skip
    with pytest.raises(ComparisonError, match="metric is one of"):
        compare_runs([tmp_path], metric="speed")


def test_compute_time_from_wall_seconds_or_integrated_throughput(tmp_path):
    write_run(tmp_path, "a", successes=[0, 0, 0, 0], steps_per_s=50.0)
    write_run(tmp_path, "b", algo="sac", successes=[0, 0, 0, 0], steps_per_s=100.0,
              wall_seconds=False)  # fmt: skip
    table = compare_runs([tmp_path], reps=10).compute_time.set_index("variant")
    assert table.loc["cac", "wall_hours"] == pytest.approx(4000 / 50 / 3600)
    assert table.loc["sac", "wall_hours"] == pytest.approx(4000 / 100 / 3600)
    assert table.loc["cac", "wall_hours_per_1m_steps"] == pytest.approx(1e6 / 50 / 3600)


def test_the_shipped_hammer_study_compares():
    comparison = compare_runs(["checkpoints"], reps=200)
    assert comparison.variants == ["cac", "sac"] and comparison.budget_steps == {
        "metaworld/hammer-v3": 500_000
    }
    assert comparison.curves.query("metric == 'success_rate'")["step"].max() == 500_000
    hours = comparison.compute_time.set_index("variant")["wall_hours"]
    assert 0.1 < hours["cac"] < 24 and 0.1 < hours["sac"] < 24
    record = comparison.to_record()
    assert record["aggregates"] and record["runs"][0]["task_id"] == "metaworld/hammer-v3"


def test_bad_sources_are_clear_errors(tmp_path):
    with pytest.raises(ComparisonError, match="does not exist"):
        compare_runs([tmp_path / "missing"])
    with pytest.raises(ComparisonError, match="no runs found"):
        compare_runs([tmp_path])
    write_run(tmp_path, "empty", returns=[])
    with pytest.raises(ComparisonError, match="none of the runs has an evaluation"):
        compare_runs([tmp_path])
    (tmp_path / "broken").mkdir()
    (tmp_path / "broken" / "run.json").write_text("{not json")
    write_run(tmp_path, "fine", successes=[1.0])
    comparison = compare_runs([tmp_path], reps=10)
    assert any("skipped" in w and "broken" in w for w in comparison.warnings)
    assert any("has no evaluations yet" in w for w in comparison.warnings)
    assert not any(str(tmp_path) in w for w in comparison.warnings)


def test_runs_are_named_by_the_shortest_tail_that_tells_them_apart(tmp_path):
    write_run(tmp_path / "study-a", "cac-0", successes=[0.5])
    write_run(tmp_path / "study-b", "cac-0", seed=1, successes=[1.0])
    write_run(tmp_path / "study-b", "sac-0", algo="sac", successes=[0.0])
    comparison = compare_runs([tmp_path], reps=10)
    assert comparison.runs["run"].tolist() == ["study-a/cac-0", "study-b/cac-0", "sac-0"]
    assert comparison.run_paths == [
        (tmp_path / name).resolve() for name in ("study-a/cac-0", "study-b/cac-0", "study-b/sac-0")
    ]


def test_the_final_training_success_counts_the_training_episodes_of_the_last_tenth(tmp_path):
    with RunBuilder(tmp_path / "run", task_id="metaworld/reach-v3") as run:
        for step in range(1000, 10_001, 1000):
            run.train(step, episodes=step // 200, episode_success=0.2 * (step >= 9000))
            run.evaluation(step, mean_return=1.0, success_rate=0.0)
    comparison = compare_runs([tmp_path], reps=10)
    # The last tenth of 10k steps is the one record at 10k: 1 of its 5 episodes succeeded.
    assert comparison.runs["final_training_success"].tolist() == [0.2]
    assert comparison.runs["final_success_rate"].tolist() == [0.0]
    # Its curve: at each evaluation, the training episodes since the evaluation before.
    curve = comparison.curves[comparison.curves["metric"] == "training_success"]
    assert curve["step"].tolist() == list(range(1000, 10_001, 1000))
    assert curve["mean"].tolist() == pytest.approx([0.0] * 8 + [0.2, 0.2])


def test_foreign_streams_with_missing_or_odd_values_still_compare(tmp_path):
    with RunBuilder(tmp_path / "odd", task_id="metaworld/reach-v3") as run:
        run.train(100, loss=1.0)  # no throughput, no wall time
        run.evaluation(100, success_rate="high", mean_return=3.0)
        run.evaluation(200, success_rate=0.5, mean_return=None)
    comparison = compare_runs([tmp_path], reps=20)
    assert comparison.runs["final_success_rate"].tolist() == [0.5]
    assert comparison.runs["final_return"].tolist() == [3.0]
    assert np.isnan(comparison.compute_time["wall_hours"].iloc[0])
    assert comparison.to_record()["compute_time"][0]["wall_hours"] is None
