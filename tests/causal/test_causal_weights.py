"""causal_weights: from a causal-step matrix to the weights CAC uses, degenerate data included."""

import json

import numpy as np
import pytest

from cac_explain.causal import (
    ColumnLayout,
    causal_weights,
    constant_columns,
    weights_from_reward_row,
)
from cac_explain.envs.random_rollout import random_action_transitions


def known_reward_data(n=6000, seed=0):
    """r = 2 a0 - a2 + 0.5 s1 + noise, with independent uniform states and actions."""
    rng = np.random.default_rng(seed)
    s = rng.uniform(-1, 1, (n, 3))
    a = rng.uniform(-1, 1, (n, 3))
    r = 2.0 * a[:, 0] - 1.0 * a[:, 2] + 0.5 * s[:, 1] + 0.2 * rng.uniform(-1, 1, n)
    return ColumnLayout(3, 3).stack(s, a, r)


@pytest.mark.parametrize("reward_as_sink", [False, True])
@pytest.mark.parametrize("method", ["directlingam", "lingam"])
def test_recovers_the_reward_row_of_a_known_model(method, reward_as_sink):
    result = causal_weights(
        known_reward_data(), ColumnLayout(3, 3), method=method, reward_as_sink=reward_as_sink
    )
    assert result.fallback_reason is None
    np.testing.assert_allclose(result.action_coefficients, [2.0, 0.0, -1.0], atol=0.03)
    np.testing.assert_allclose(result.observation_coefficients, [0.0, 0.5, 0.0], atol=0.03)
    np.testing.assert_allclose(result.weights, weights_from_reward_row([2.0, 0.0, -1.0]), atol=0.05)
    assert result.n_samples == 6000 and result.seconds > 0 and result.method == method


def test_ours_and_lingam_agree_on_halfcheetah_random_data():
    t = random_action_transitions("gym/HalfCheetah-v5", 2000, seed=0)
    layout = ColumnLayout(t.observations.shape[1], t.actions.shape[1])
    data = layout.stack(t.observations, t.actions, t.rewards)
    ours = causal_weights(data, layout)
    reference = causal_weights(data, layout, method="lingam")
    assert ours.causal_order == reference.causal_order
    np.testing.assert_allclose(ours.weights, reference.weights, atol=1e-8)
    # Random actions on HalfCheetah do move the reward, unequally across the six joints.
    assert np.ptp(ours.weights) > 0.1


def test_hammer_random_data_drops_constant_columns_and_stays_uniform():
    t = random_action_transitions("metaworld/hammer-v3", 1500, seed=0)
    layout = ColumnLayout(39, 4)
    data = layout.stack(t.observations, t.actions, t.rewards)
    result = causal_weights(data, layout)
    assert result.dropped_columns == tuple(np.flatnonzero(constant_columns(data)))
    assert len(result.dropped_columns) >= 10  # the absent second object at least
    assert result.observation_coefficients[list(result.dropped_columns)].tolist() == [0.0] * len(
        result.dropped_columns
    )
    assert result.fallback_reason is None
    # Under random actions the adaptive lasso keeps no action -> reward edge on hammer.
    np.testing.assert_array_equal(result.weights, np.ones(4))
    assert result.causal_order is not None and layout.reward_column in result.causal_order


def test_weights_transform_is_finite_and_averages_one():
    w = weights_from_reward_row(np.array([800.0, -3.0, 0.0, 1.0]))
    assert np.isfinite(w).all() and (w >= 0).all()
    assert w.mean() == pytest.approx(1.0)
    assert np.argmax(w) == 0
    np.testing.assert_array_equal(weights_from_reward_row(np.zeros(5)), np.ones(5))


def assert_uniform_fallback(result, reason_pattern):
    assert result.fallback_reason is not None
    assert pytest.approx(1.0) == result.weights.mean()
    np.testing.assert_array_equal(result.weights, np.ones_like(result.weights))
    assert np.isfinite(result.action_coefficients).all()
    assert np.isfinite(result.observation_coefficients).all()
    assert __import__("re").search(reason_pattern, result.fallback_reason)


def test_nan_gives_uniform_weights_and_a_reason():
    data = known_reward_data(500)
    data[7, 1] = np.nan
    data[9, 6] = np.inf
    assert_uniform_fallback(causal_weights(data, ColumnLayout(3, 3)), r"2 of 500 .*NaN or inf")


def test_too_few_samples_give_uniform_weights():
    assert_uniform_fallback(causal_weights(known_reward_data(6), ColumnLayout(3, 3)), "too few")


def test_constant_reward_gives_uniform_weights():
    data = known_reward_data(500)
    data[:, -1] = 0.0  # a sparse task before its first success
    assert_uniform_fallback(causal_weights(data, ColumnLayout(3, 3)), "reward is constant")


def test_constant_actions_give_uniform_weights():
    data = known_reward_data(500)
    data[:, 3:6] = 1.0  # saturated actions
    assert_uniform_fallback(causal_weights(data, ColumnLayout(3, 3)), "every action column")


def test_duplicated_observation_is_dropped_and_reported():
    base = known_reward_data(3000)
    layout = ColumnLayout(4, 3)
    data = np.column_stack([base[:, :3], 3.0 * base[:, 1] - 2.0, base[:, 3:]])
    result = causal_weights(data, layout)
    assert result.fallback_reason is None
    assert 3 in result.dropped_columns or 1 in result.dropped_columns
    np.testing.assert_allclose(result.action_coefficients, [2.0, 0.0, -1.0], atol=0.03)


def test_bad_shapes_and_methods_are_clear_errors():
    with pytest.raises(ValueError, match=r"shape \(n, 7\)"):
        causal_weights(np.zeros((10, 5)), ColumnLayout(3, 3))
    with pytest.raises(ValueError, match="unknown causal method"):
        causal_weights(known_reward_data(100), ColumnLayout(3, 3), method="pc")


def test_record_is_json_serialisable():
    result = causal_weights(known_reward_data(800), ColumnLayout(3, 3))
    record = json.loads(json.dumps(result.to_record()))
    assert record["weights"] == pytest.approx(result.weights.tolist())
    assert record["causal_order"] == list(result.causal_order)
    assert record["reward_position"] == result.causal_order.index(6)


@pytest.mark.slow  # over 10 s; `make test-slow` (and CI) runs it
def test_ace_method_reproduces_lingam_on_raw_columns():
    import warnings

    import lingam

    t = random_action_transitions("metaworld/hammer-v3", 300, seed=1)
    layout = ColumnLayout(39, 4)
    data = layout.stack(t.observations, t.actions, t.rewards)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        reference = lingam.DirectLiNGAM().fit(data)
    result = causal_weights(data, layout, method="ace")
    np.testing.assert_array_equal(
        result.action_coefficients, reference.adjacency_matrix_[-1, layout.action_columns]
    )
    assert result.causal_order == tuple(range(44))  # constant columns: lingam's identity order
    assert result.dropped_columns == ()
    # ...which makes its reward row, in effect, the sink regression on the varying columns (BIC's
    # noise variance still counts the constant columns as predictors, a small-n difference).
    sink = causal_weights(data, layout, reward_as_sink=True)
    np.testing.assert_allclose(result.action_coefficients, sink.action_coefficients, atol=5e-3)
