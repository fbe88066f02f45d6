"""rliable's aggregate metrics and stratified bootstrap, against rliable and known answers."""

import numpy as np
import pytest
from rliable import metrics as rliable_metrics

from cac_explain.compare import (
    AGGREGATES,
    interval_estimates,
    probability_of_improvement,
    stratified_bootstrap,
)

# 4 runs x 3 tasks, worked by hand: task means 0.25, 0.5, 0.875.
SCORES = np.array([
    [0.0, 0.5, 1.0],
    [0.0, 0.5, 1.0],
    [0.5, 0.5, 0.5],
    [0.5, 0.5, 1.0],
])  # fmt: skip
KNOWN = {
    "Median": 0.5,
    "Mean": (0.25 + 0.5 + 0.875) / 3,
    # 12 scores sorted: 0 0 .5 .5 .5 .5 .5 .5 1 1 1 ... trimming 3 from each end leaves six 0.5s.
    "IQM": 0.5,
    "Optimality Gap": 1 - np.mean(SCORES),
}
RLIABLE = {
    "Median": rliable_metrics.aggregate_median,
    "IQM": rliable_metrics.aggregate_iqm,
    "Mean": rliable_metrics.aggregate_mean,
    "Optimality Gap": rliable_metrics.aggregate_optimality_gap,
}


def test_point_estimates_match_the_worked_example():
    estimates = interval_estimates(SCORES, reps=200)
    for name, value in KNOWN.items():
        assert estimates[name].estimate == pytest.approx(value), name
        assert estimates[name].n_tasks == 3 and estimates[name].n_runs == 12


@pytest.mark.parametrize("seed", range(5))
def test_point_estimates_equal_rliable_on_random_score_matrices(seed):
    rng = np.random.default_rng(seed)
    scores = rng.beta(0.7, 0.7, size=(int(rng.integers(2, 9)), int(rng.integers(1, 12))))
    scores[rng.random(scores.shape) < 0.2] = 1.0  # ties at the optimum, as success rates have
    estimates = interval_estimates(scores, reps=10)
    for name, reference in RLIABLE.items():
        assert estimates[name].estimate == pytest.approx(float(reference(scores)), abs=1e-12)


def test_probability_of_improvement_equals_rliable():
    rng = np.random.default_rng(3)
    x, y = rng.random((5, 4)), rng.random((6, 4))
    y[:, 0] = x[0, 0]  # ties count one half
    assert probability_of_improvement(x, y) == pytest.approx(
        rliable_metrics.probability_of_improvement(x, y)
    )
    assert probability_of_improvement(x, x) == pytest.approx(0.5)


def test_the_bootstrap_resamples_runs_within_each_task():
    tasks = [np.array([0.0, 1.0]), np.array([10.0, 20.0, 30.0])]
    replicates = stratified_bootstrap(tasks, 500, np.random.default_rng(0))
    assert [r.shape for r in replicates] == [(500, 2), (500, 3)]
    assert set(np.unique(replicates[0])) == {0.0, 1.0}
    assert set(np.unique(replicates[1])) == {10.0, 20.0, 30.0}  # never mixed across tasks


def test_intervals_contain_the_estimate_and_shrink_with_more_runs():
    rng = np.random.default_rng(1)
    few, many = rng.random((3, 5)), rng.random((60, 5))
    small = interval_estimates(few, reps=2000)
    large = interval_estimates(many, reps=2000)
    for name in AGGREGATES:
        assert small[name].low <= small[name].estimate <= small[name].high
        assert large[name].high - large[name].low < small[name].high - small[name].low


def test_identical_runs_give_zero_width_intervals_and_a_fixed_seed_repeats():
    scores = np.tile([[0.2, 0.9, 0.4]], (4, 1))
    for estimate in interval_estimates(scores, reps=300).values():
        assert estimate.low == pytest.approx(estimate.estimate) == pytest.approx(estimate.high)
    rng_scores = np.random.default_rng(2).random((5, 3))
    assert interval_estimates(rng_scores, seed=7) == interval_estimates(rng_scores, seed=7)
    assert interval_estimates(rng_scores, seed=7) != interval_estimates(rng_scores, seed=8)


def test_the_percentile_interval_covers_the_true_mean_about_95_percent_of_the_time():
    # Scores drawn from a known distribution (uniform, mean 0.5): the 95% interval of the mean
    # over 8 runs x 4 tasks should contain 0.5 in roughly 95% of repeated experiments.
    rng = np.random.default_rng(11)
    hits = 0
    trials = 200
    for trial in range(trials):
        estimate = interval_estimates(rng.random((8, 4)), metrics=["Mean"], reps=400, seed=trial)
        hits += estimate["Mean"].low <= 0.5 <= estimate["Mean"].high
    assert 0.88 <= hits / trials <= 0.99


def test_ragged_tasks_and_bad_input():
    ragged = [np.array([0.0, 1.0, 1.0]), np.array([0.5])]
    estimates = interval_estimates(ragged, reps=100)
    assert estimates["Mean"].estimate == pytest.approx((2 / 3 + 0.5) / 2)
    assert estimates["IQM"].n_runs == 4
    with pytest.raises(ValueError, match="finite"):
        interval_estimates(np.array([[0.1, np.nan]]))
    with pytest.raises(ValueError, match="at least one run"):
        interval_estimates([np.array([0.1]), np.array([])])
    with pytest.raises(ValueError, match="unknown aggregate"):
        interval_estimates(SCORES, metrics=["Max"])
    with pytest.raises(ValueError, match="runs x tasks"):
        interval_estimates(np.zeros(3))
