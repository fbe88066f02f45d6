"""Linear Dagma (Bello et al. 2022) as a causal method: known graphs, the reward row, bad data."""

import json
import re

import numpy as np
import pytest

from cac_explain.causal import METHODS, ColumnLayout, Dagma, causal_weights
from cac_explain.causal.dagma import topological_order
from cac_explain.causal.synthetic import random_linear_sem
from cac_explain.training import TrainConfig


def structural_hamming_distance(estimated: np.ndarray, true: np.ndarray) -> int:
    """Missing plus extra plus reversed edges (a reversed edge counts once)."""
    e, t = estimated != 0, true != 0
    skeleton_errors = int(np.triu((e | e.T) != (t | t.T)).sum())
    reversed_edges = int((e & t.T & ~t).sum())
    return skeleton_errors + reversed_edges


def known_reward_data(n=4000, seed=0):
    """r = 2 a0 - a2 + 0.5 s1 + noise, with independent uniform states and actions."""
    rng = np.random.default_rng(seed)
    s = rng.uniform(-1, 1, (n, 3))
    a = rng.uniform(-1, 1, (n, 3))
    r = 2.0 * a[:, 0] - 1.0 * a[:, 2] + 0.5 * s[:, 1] + 0.2 * rng.uniform(-1, 1, n)
    return ColumnLayout(3, 3).stack(s, a, r)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_recovers_known_graphs_on_raw_columns(seed):
    sem = random_linear_sem(10, 2000, seed=seed, noise="mixed", edge_probability=0.3)
    model = Dagma(standardize=False).fit(sem.data)
    assert model.is_dag_
    assert structural_hamming_distance(model.adjacency_matrix_, sem.adjacency) <= 2
    # Found edges have the true sign. (Not the true size: the l2 score assumes equal noise
    # variances, these SEMs have unequal ones, so coefficients are off by up to ~40%.)
    kept = (model.adjacency_matrix_ != 0) & (sem.adjacency != 0)
    assert kept.sum() >= 0.8 * (sem.adjacency != 0).sum()
    assert (np.sign(model.adjacency_matrix_[kept]) == np.sign(sem.adjacency[kept])).all()


def test_standardised_fit_is_unit_free_and_reported_in_raw_units():
    sem = random_linear_sem(6, 1500, seed=3, noise="uniform", edge_probability=0.5)
    units = np.array([1.0, 1000.0, 0.01, 5.0, 1.0, 0.2])
    plain = Dagma().fit(sem.data)
    rescaled = Dagma().fit(sem.data * units)
    assert (plain.adjacency_matrix_ != 0).any()
    # x_i' = u_i x_i turns B[i, j] into B[i, j] u_i / u_j, and nothing else changes.
    np.testing.assert_allclose(
        rescaled.adjacency_matrix_,
        plain.adjacency_matrix_ * units[:, None] / units[None, :],
        rtol=1e-6,
        atol=1e-9,
    )


def test_a_declared_sink_gets_no_outgoing_edge():
    sem = random_linear_sem(8, 2000, seed=4, noise="mixed", edge_probability=0.4)
    source = int(np.argmax((sem.adjacency != 0).sum(axis=0)))  # the variable with most children
    free = Dagma(standardize=False).fit(sem.data)
    assert np.count_nonzero(free.adjacency_matrix_[:, source]) >= 2
    held = Dagma(standardize=False, sinks=[source]).fit(sem.data)
    assert np.count_nonzero(held.adjacency_matrix_[:, source]) == 0
    assert held.causal_order_[-1] == source or not held.adjacency_matrix_[source].any()


def test_topological_order():
    chain = np.zeros((3, 3))
    chain[0, 2] = chain[1, 0] = 1.0  # 2 -> 0 -> 1
    assert topological_order(chain) == [2, 0, 1]
    chain[2, 1] = 1.0  # 1 -> 2 closes a cycle
    assert topological_order(chain) is None


def test_reward_row_ranks_the_actions():
    # Only with the sink prior: on standardised columns the l2 score of a -> r equals that of
    # r -> a, so without it the orientation is arbitrary (docs/causal.md).
    layout = ColumnLayout(3, 3)
    result = causal_weights(known_reward_data(), layout, method="dagma", reward_as_sink=True)
    assert result.fallback_reason is None and result.method == "dagma"
    # Raw units, as DirectLiNGAM reports them; the l1 penalty shrinks them a little.
    np.testing.assert_allclose(result.action_coefficients, [2.0, 0.0, -1.0], atol=0.1)
    assert list(np.argsort(-result.weights)) == [0, 1, 2]
    assert result.weights.mean() == pytest.approx(1.0)
    assert result.causal_order is not None
    assert result.reward_position == result.causal_order.index(layout.reward_column)
    record = json.loads(json.dumps(result.to_record()))
    assert record["method"] == "dagma" and record["weights"] == pytest.approx(result.weights)


def degenerate_cases():
    nan = known_reward_data(500)
    nan[7, 1] = np.nan
    constant_reward = known_reward_data(500)
    constant_reward[:, -1] = 0.0
    constant_actions = known_reward_data(500)
    constant_actions[:, 3:6] = 1.0
    return [
        (nan, r"1 of 500 .*NaN or inf"),
        (known_reward_data(6), "too few"),
        (constant_reward, "reward is constant"),
        (constant_actions, "every action column"),
    ]


@pytest.mark.parametrize("case", range(4))
def test_degenerate_data_gives_uniform_weights_and_a_reason(case):
    data, reason = degenerate_cases()[case]
    result = causal_weights(data, ColumnLayout(3, 3), method="dagma")
    assert result.fallback_reason is not None and re.search(reason, result.fallback_reason)
    np.testing.assert_array_equal(result.weights, np.ones(3))
    assert np.isfinite(result.action_coefficients).all()


def test_constant_observations_are_dropped_before_the_fit():
    base = known_reward_data(2000)
    layout = ColumnLayout(4, 3)
    data = np.column_stack([base[:, :3], np.full(len(base), 0.7), base[:, 3:]])
    result = causal_weights(data, layout, method="dagma", reward_as_sink=True)
    assert result.dropped_columns == (3,) and result.fallback_reason is None
    assert result.observation_coefficients[3] == 0.0
    assert list(np.argsort(-result.weights)) == [0, 1, 2]


def test_training_accepts_dagma():
    assert "dagma" in METHODS
    assert TrainConfig(task_id="gym/Pendulum-v1", causal_method="dagma").causal_method == "dagma"


@pytest.mark.slow
def test_one_causal_step_on_hammer_sized_data():
    """n = 5000, p = 44 (hammer-v3's layout), on a SEM whose last column is a sink."""
    sem = random_linear_sem(44, 5000, seed=0, noise="mixed", edge_probability=0.1)
    order = sem.causal_order
    columns = [c for c in order if c != order[-1]] + [order[-1]]
    data = sem.data[:, columns]
    truth = sem.adjacency[np.ix_(columns, columns)]
    layout = ColumnLayout(39, 4)
    result = causal_weights(data, layout, method="dagma", reward_as_sink=True)
    assert result.fallback_reason is None
    true_row = truth[-1, layout.action_columns]
    np.testing.assert_allclose(result.action_coefficients, true_row, atol=0.15)
    assert result.seconds < 30
