"""Bootstrap intervals of a causal step, and standardized, de-collinearised effects."""

import numpy as np
import pytest

from cac_explain.causal import ColumnLayout, causal_weights
from cac_explain.causal.uncertainty import bootstrap_causal_weights, grouped_effects

LAYOUT = ColumnLayout(n_observations=3, n_actions=2)
# r = 0.8 a0 - 0.5 a1 + 0.6 o0 + e: the reward row over [o0, o1, o2, a0, a1].
TRUE_ROW = np.array([0.6, 0.0, 0.0, 0.8, -0.5])


def scm_sample(n: int, rng: np.random.Generator) -> np.ndarray:
    observations = rng.laplace(size=(n, 3))
    actions = rng.uniform(-1, 1, size=(n, 2))
    noise = rng.laplace(scale=0.3, size=n)
    rewards = observations @ TRUE_ROW[:3] + actions @ TRUE_ROW[3:] + noise
    return LAYOUT.stack(observations, actions, rewards)


def test_ninety_percent_intervals_cover_the_true_coefficients():
    rng = np.random.default_rng(0)
    covered, total = 0, 0
    for draw in range(40):
        data = scm_sample(400, rng)
        boot = bootstrap_causal_weights(
            data, LAYOUT, 60, reward_as_sink=True, level=0.9, random_state=draw
        )
        record = boot.to_record()
        lo = np.r_[record["observation_coefficients_lo"], record["action_coefficients_lo"]]
        hi = np.r_[record["observation_coefficients_hi"], record["action_coefficients_hi"]]
        nonzero = TRUE_ROW != 0  # the lasso sets true zeros to exactly 0: no coverage to check
        covered += int(((lo <= TRUE_ROW) & (TRUE_ROW <= hi))[nonzero].sum())
        total += int(nonzero.sum())
    assert 0.80 <= covered / total <= 0.98, covered / total


def test_intervals_are_reproducible_and_hold_the_estimate():
    data = scm_sample(400, np.random.default_rng(1))
    first = bootstrap_causal_weights(data, LAYOUT, 30, reward_as_sink=True, random_state=[0, 5])
    again = bootstrap_causal_weights(data, LAYOUT, 30, reward_as_sink=True, random_state=[0, 5])
    assert first.to_record() == again.to_record()
    record = first.to_record()
    assert record["n_resamples"] == 30 and record["ci_level"] == 0.9
    point = causal_weights(data, LAYOUT, reward_as_sink=True)
    assert np.all(np.array(record["weights_lo"]) <= point.weights + 1e-12)
    assert np.all(point.weights <= np.array(record["weights_hi"]) + 1e-12)
    assert np.all(np.array(record["weights_lo"]) < np.array(record["weights_hi"]))


def test_degenerate_resamples_are_counted_not_averaged():
    data = scm_sample(200, np.random.default_rng(2))
    data[:, LAYOUT.reward_column] = 0.0
    data[0, LAYOUT.reward_column] = 1.0  # most resamples miss the one informative row
    boot = bootstrap_causal_weights(data, LAYOUT, 20, reward_as_sink=True, random_state=0)
    assert boot.n_failed > 0 and len(boot.weights) == 20 - boot.n_failed


NAMES = ("hand x", "hand y", "previous hand x", "previous hand y", "lever a", "lever b")


def collinear_sample(n: int, rng: np.random.Generator):
    """hand x and its previous frame nearly equal; lever a and b collinear, unnamed as such."""
    x = np.cumsum(rng.laplace(scale=0.05, size=n))
    previous_x = x - rng.laplace(scale=0.002, size=n)
    y = rng.laplace(size=n)
    previous_y = y - rng.laplace(scale=0.3, size=n)
    lever_a = rng.laplace(size=n)
    lever_b = lever_a + rng.laplace(scale=0.01, size=n)
    observations = np.column_stack([x, y, previous_x, previous_y, lever_a, lever_b])
    rewards = 2.0 * x + 0.5 * lever_a + rng.laplace(scale=0.1, size=n)
    return observations, rewards


def test_a_quantity_and_its_previous_frame_are_one_level_and_one_change_effect():
    observations, rewards = collinear_sample(3000, np.random.default_rng(3))
    layout = ColumnLayout(6, 1)
    actions = np.random.default_rng(4).uniform(-1, 1, size=(3000, 1))
    data = layout.stack(observations, actions, rewards)
    fit = causal_weights(data, layout, reward_as_sink=False)
    raw = fit.observation_coefficients
    boot = bootstrap_causal_weights(data, layout, 30, random_state=0)
    effects = grouped_effects(observations, rewards, NAMES, raw, boot.observation_coefficients)
    by_name = {effect.name: effect for effect in effects}
    # One level and one change effect of hand x, made of both columns, instead of two raw ones.
    level, change = by_name["hand x (level)"], by_name["hand x (change)"]
    assert level.columns == change.columns == (0, 2)
    assert not any(effect.name in ("hand x", "previous hand x") for effect in effects)
    # The level carries the effect: 2 x per unit, in reward sds per sd of the level.
    expected = 2.0 * observations[:, 0].std() / rewards.std()
    assert level.value == pytest.approx(expected, rel=0.05)
    assert level.lo <= level.value <= level.hi
    assert abs(change.value) < 0.1 * abs(level.value)
    # Collinear columns the names do not pair are found from the data and summed.
    (lever,) = [effect for effect in effects if effect.kind == "group"]
    assert lever.columns == (4, 5) and lever.name == "lever a + lever b (collinear)"
    expected_lever = 0.5 * observations[:, 4].std() / rewards.std()
    assert lever.value == pytest.approx(expected_lever, rel=0.1)


def test_effects_without_resamples_have_no_interval():
    observations, rewards = collinear_sample(500, np.random.default_rng(5))
    effects = grouped_effects(observations, rewards, NAMES, np.ones(6))
    assert effects and all(effect.lo is None and effect.hi is None for effect in effects)
    assert grouped_effects(observations, np.zeros(500), NAMES, np.ones(6)) == []
