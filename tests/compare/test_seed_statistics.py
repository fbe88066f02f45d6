"""What a handful of seeds can say: interval names, P(X > Y) with its interval, power analysis."""

import numpy as np
import pytest

from cac_explain.compare.aggregates import (
    MIN_SEEDS_FOR_CI,
    RANGE_NAME,
    interval_estimates,
    interval_name,
    seed_band,
)
from cac_explain.compare.seed_statistics import (
    COVERAGE_DISTRIBUTIONS,
    bootstrap_coverage,
    detectable_difference,
    improvement_interval,
    pooled_sd,
    seeds_needed,
    seeds_needed_for,
    t_test_power,
)


def test_power_and_sample_sizes_match_the_textbook_values():
    # Cohen's (1988) table, two-sided alpha 0.05, power 0.8: d = 0.5 needs 64 per group,
    # d = 0.8 needs 26, d = 1.0 needs 17 (the same from G*Power's noncentral t).
    assert seeds_needed(0.5, 1.0) == 64
    assert seeds_needed(0.8, 1.0) == 26
    assert seeds_needed(1.0, 1.0) == 17
    assert t_test_power(64, 64, 0.5) == pytest.approx(0.80, abs=0.005)
    assert t_test_power(63, 63, 0.5) < 0.8
    # Power grows with the effect and with the seeds; at no effect it is the level.
    assert t_test_power(10, 10, 0.0) == pytest.approx(0.05, abs=1e-9)
    assert t_test_power(10, 10, 1.0) < t_test_power(20, 20, 1.0) < t_test_power(20, 20, 1.5)


def test_the_detectable_difference_is_where_the_power_reaches_80_percent():
    sd = 0.34
    smallest = detectable_difference(3, 3, sd)
    assert t_test_power(3, 3, smallest / sd) == pytest.approx(0.8, abs=1e-6)
    # Three seeds a side detect only differences above 1.0 of success rate at this spread.
    assert smallest > 1.0
    needed = seeds_needed(0.2, sd)
    assert (
        detectable_difference(needed, needed, sd)
        <= 0.2
        < detectable_difference(needed - 1, needed - 1, sd)
    )
    assert detectable_difference(1, 3, sd) is None
    assert detectable_difference(3, 3, 0.0) is None
    assert seeds_needed(0.2, 0.0) is None and seeds_needed(0.2, float("nan")) is None


def test_seeds_needed_for_a_pair_reads_the_pooled_spread():
    x, y = np.array([0.0, 0.0, 0.8]), np.array([0.2, 0.0, 0.0])
    sd = pooled_sd(x, y)
    assert sd == pytest.approx(np.sqrt((np.var(x, ddof=1) * 2 + np.var(y, ddof=1) * 2) / 4))
    analysis = seeds_needed_for("task", "cac", x, "sac", y)
    assert analysis.n_x == analysis.n_y == 3
    assert analysis.seeds_needed[0.2] == seeds_needed(0.2, sd)
    assert analysis.seeds_needed[0.1] > analysis.seeds_needed[0.2] > analysis.seeds_needed[0.3]


def test_a_percentile_bootstrap_over_three_seeds_covers_about_75_percent():
    # At n = 3 the interval is [min, max]: it holds a symmetric distribution's centre unless all
    # three fall on one side, 1 - 2 / 8 = 75 % of the time.
    coverage = bootstrap_coverage(3, "normal", trials=4000, reps=400)
    assert coverage == pytest.approx(0.75, abs=0.025)
    # And far below the nominal 95 % for success rates that are mostly zero.
    assert bootstrap_coverage(3, "mostly zero", trials=2000, reps=400) < 0.75


@pytest.mark.parametrize("distribution", sorted(COVERAGE_DISTRIBUTIONS))
def test_min_seeds_for_ci_is_where_the_bootstrap_covers_90_percent(distribution):
    # The documented choice: from MIN_SEEDS_FOR_CI seeds the 95 % bootstrap covers at least
    # about 90 % (Monte Carlo error of 2000 trials: about 0.007), a few seeds fewer it does not.
    assert bootstrap_coverage(MIN_SEEDS_FOR_CI, distribution, reps=500) >= 0.89
    assert bootstrap_coverage(6, distribution, reps=500) < 0.88


def test_bands_below_the_threshold_are_the_seeds_range():
    rng = np.random.default_rng(0)
    few = rng.random((3, 5))
    mean, low, high, name = seed_band(few, 500, 0.95, rng)
    assert name == RANGE_NAME == interval_name(3)
    np.testing.assert_array_equal(low, few.min(axis=0))
    np.testing.assert_array_equal(high, few.max(axis=0))
    np.testing.assert_allclose(mean, few.mean(axis=0))
    many = rng.random((MIN_SEEDS_FOR_CI, 5))
    _, low, high, name = seed_band(many, 500, 0.95, rng)
    assert name == "95% CI" == interval_name(MIN_SEEDS_FOR_CI)
    assert (low > many.min(axis=0)).all() and (high < many.max(axis=0)).all()


def test_aggregate_intervals_are_named_by_the_runs_over_all_tasks():
    few = interval_estimates([np.array([0.0, 0.0, 0.8])], reps=200)
    assert few["Mean"].interval == RANGE_NAME
    assert (few["Mean"].low, few["Mean"].high) == (0.0, pytest.approx(0.8))
    assert (few["Optimality Gap"].low, few["Optimality Gap"].high) == (pytest.approx(0.2), 1.0)
    rng = np.random.default_rng(1)
    many = interval_estimates([rng.random(20), rng.random(MIN_SEEDS_FOR_CI)], reps=500)
    assert {estimate.interval for estimate in many.values()} == {"95% CI"}
    two_small = [np.array([0.1, 0.5, 0.2, 0.9]), np.array([0.0, 0.3, 0.6])]
    small = interval_estimates(two_small, reps=200)
    assert small["IQM"].interval == RANGE_NAME
    assert small["Mean"].low == pytest.approx((0.1 + 0.0) / 2)
    assert small["Mean"].high == pytest.approx((0.9 + 0.6) / 2)


def test_probability_of_improvement_has_an_interval_named_for_its_seeds():
    three = improvement_interval([np.array([0.0, 0.0, 0.8])], [np.array([0.2, 0.0, 0.0])])
    assert three.probability == pytest.approx(5 / 9)
    assert three.low <= three.probability <= three.high
    assert three.high - three.low > 0.5  # three seeds a side say little
    assert "under-covers" in three.interval and (three.n_x, three.n_y) == (3, 3)
    rng = np.random.default_rng(2)
    better = improvement_interval([rng.normal(1.0, 1.0, 30)], [rng.normal(0.0, 1.0, 30)])
    assert better.interval == "95% CI"
    assert 0.5 < better.low < better.probability < better.high <= 1.0
    with pytest.raises(ValueError, match="same tasks"):
        improvement_interval([np.ones(3)], [np.ones(3), np.ones(3)])
