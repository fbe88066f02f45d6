"""cac_explain.causal.DirectLiNGAM gives lingam.DirectLiNGAM's answers."""

import warnings

import lingam
import numpy as np
import pytest

from cac_explain.causal import DegenerateDataError, DirectLiNGAM, constant_columns
from cac_explain.causal.synthetic import random_linear_sem
from cac_explain.envs.random_rollout import random_action_transitions

# (n_features, n_samples, seed, noise): varied sizes, seeds and noise shapes.
SEM_CASES = [
    (3, 500, 0, "uniform"),
    (5, 800, 1, "laplace"),
    (6, 1000, 2, "exponential"),
    (7, 1500, 3, "student_t"),
    (8, 1000, 4, "mixed"),
    (9, 2000, 5, "uniform"),
    (10, 1200, 6, "laplace"),
    (11, 3000, 7, "mixed"),
    (12, 2000, 8, "exponential"),
    (14, 2500, 9, "uniform"),
    (16, 1000, 10, "mixed"),
]


def lingam_fit(X, prior_knowledge=None):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return lingam.DirectLiNGAM(prior_knowledge=prior_knowledge).fit(X)


def assert_same_model(ours, reference):
    assert list(ours.causal_order_) == [int(c) for c in reference.causal_order_]
    np.testing.assert_allclose(
        ours.adjacency_matrix_, reference.adjacency_matrix_, rtol=0, atol=1e-8
    )


@pytest.mark.parametrize(("p", "n", "seed", "noise"), SEM_CASES)
def test_matches_lingam_on_random_sems(p, n, seed, noise):
    X = random_linear_sem(p, n, seed, noise).data
    ours = DirectLiNGAM().fit(X)
    assert_same_model(ours, lingam_fit(X))


@pytest.mark.parametrize(("p", "n", "seed", "noise"), SEM_CASES[:4])
def test_float64_scoring_gives_the_same_model(p, n, seed, noise):
    X = random_linear_sem(p, n, seed, noise).data
    fast, exact = DirectLiNGAM().fit(X), DirectLiNGAM(precision="float64").fit(X)
    assert fast.causal_order_ == exact.causal_order_
    np.testing.assert_array_equal(fast.adjacency_matrix_, exact.adjacency_matrix_)
    assert exact.n_float64_rescores_ == 0


@pytest.fixture(scope="module")
def hammer_data():
    t = random_action_transitions("metaworld/hammer-v3", 1500, seed=0)
    X = np.column_stack([t.observations, t.actions, t.rewards]).astype(np.float64)
    return X[:, ~constant_columns(X)]


def test_matches_lingam_on_hammer_data(hammer_data):
    assert hammer_data.shape[1] > 20  # hand, hammer pose, goal, actions, reward all vary
    assert_same_model(DirectLiNGAM().fit(hammer_data), lingam_fit(hammer_data))


def test_reward_sink_prior_knowledge_matches_lingam(hammer_data):
    p = hammer_data.shape[1]
    prior = -np.ones((p, p))
    prior[: p - 1, p - 1] = 0  # the reward (last column) reaches no other variable
    ours = DirectLiNGAM(prior_knowledge=prior).fit(hammer_data)
    assert ours.causal_order_[-1] == p - 1
    assert_same_model(ours, lingam_fit(hammer_data, prior))


def test_path_prior_knowledge_matches_lingam():
    X = random_linear_sem(6, 1000, 11, "uniform").data
    prior = -np.ones((6, 6))
    prior[2, 4] = 1  # x4 reaches x2: x4 comes first
    prior[0, 3] = 0  # x3 does not reach x0: x0 comes first
    ours = DirectLiNGAM(prior_knowledge=prior).fit(X)
    order = ours.causal_order_
    assert order.index(4) < order.index(2) and order.index(0) < order.index(3)
    assert_same_model(ours, lingam_fit(X, prior))


def test_inconsistent_prior_knowledge_is_rejected():
    X = random_linear_sem(4, 500, 0).data
    prior = -np.ones((4, 4))
    prior[0, 1] = prior[1, 0] = 1
    with pytest.raises(ValueError, match="inconsistencies"):
        DirectLiNGAM(prior_knowledge=prior).fit(X)


def test_rows_restricts_the_regression():
    X = random_linear_sem(8, 1000, 12, "laplace").data
    full = DirectLiNGAM().fit(X)
    part = DirectLiNGAM(rows=[3, 5]).fit(X)
    assert part.causal_order_ == full.causal_order_
    assert part.estimated_rows_ == [3, 5]
    np.testing.assert_array_equal(part.adjacency_matrix_[[3, 5]], full.adjacency_matrix_[[3, 5]])
    assert np.isnan(np.delete(part.adjacency_matrix_, [3, 5], axis=0)).all()


def test_recovers_known_coefficients():
    sem = random_linear_sem(6, 20000, 13, "uniform", edge_probability=0.5)
    model = DirectLiNGAM().fit(sem.data)
    np.testing.assert_allclose(model.adjacency_matrix_, sem.adjacency, atol=0.05)


def test_constant_column_is_a_clear_error():
    X = random_linear_sem(4, 500, 0).data
    X[:, 2] = 0.7
    with pytest.raises(DegenerateDataError, match=r"columns \[2\] are constant") as info:
        DirectLiNGAM().fit(X)
    assert info.value.columns == (2,)


def test_nan_is_a_clear_error():
    X = random_linear_sem(4, 500, 0).data
    X[10, 1] = np.nan
    with pytest.raises(DegenerateDataError, match="NaN or inf"):
        DirectLiNGAM().fit(X)


def test_fewer_samples_than_features_is_a_clear_error():
    X = random_linear_sem(6, 5, 0).data
    with pytest.raises(DegenerateDataError, match="more samples than features"):
        DirectLiNGAM().fit(X)


def test_duplicated_column_names_the_collinear_column():
    X = random_linear_sem(5, 800, 1, "laplace").data
    X = np.column_stack([X, 2.0 * X[:, 1] + 1.0])
    with pytest.raises(DegenerateDataError, match="exact linear functions") as info:
        DirectLiNGAM().fit(X)
    assert set(info.value.columns) & {1, 5}


def test_constant_columns_judged_on_range_not_std():
    X = np.column_stack([np.full(1000, 0.6), np.linspace(0, 1, 1000), np.full(1000, -3e-9)])
    np.testing.assert_array_equal(constant_columns(X), [True, False, True])


def lingam_bootstrap(X, n_sampling, seed):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        np.random.seed(seed)  # noqa: NPY002 (lingam resamples from the global state)
        return lingam.DirectLiNGAM().bootstrap(X, n_sampling)


def assert_same_bootstrap(ours, reference):
    for a, b in zip(ours.resampled_indices_, reference.resampled_indices_, strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_allclose(
        ours.adjacency_matrices_, reference.adjacency_matrices_, rtol=0, atol=1e-8
    )
    np.testing.assert_allclose(ours.total_effects_, reference.total_effects_, rtol=0, atol=1e-8)
    np.testing.assert_array_equal(ours.get_probabilities(), reference.get_probabilities())
    for method in ("get_causal_direction_counts", "get_directed_acyclic_graph_counts"):
        ours_counts, reference_counts = getattr(ours, method)(), getattr(reference, method)()
        for key in reference_counts:
            np.testing.assert_array_equal(
                np.asarray(ours_counts[key]), np.asarray(reference_counts[key])
            )


@pytest.mark.parametrize(("p", "n", "seed", "noise"), [SEM_CASES[0], SEM_CASES[2], SEM_CASES[4]])
def test_bootstrap_matches_lingam_on_random_sems(p, n, seed, noise):
    X = random_linear_sem(p, n, seed, noise).data
    np.random.seed(seed)  # noqa: NPY002 (the same global state as lingam_bootstrap)
    ours = DirectLiNGAM().bootstrap(X, 8)
    assert_same_bootstrap(ours, lingam_bootstrap(X, 8, seed))
    # An explicit generator gives the same resamples as the global state seeded alike.
    again = DirectLiNGAM().bootstrap(X, 8, random_state=np.random.RandomState(seed))
    np.testing.assert_array_equal(again.adjacency_matrices_, ours.adjacency_matrices_)


def test_bootstrap_matches_lingam_on_hammer_data(hammer_data):
    """Eight varying hammer columns (lingam's path enumeration of total effects is exponential
    in the number of variables), with the actions and the reward among them."""
    X = hammer_data[:, [0, 1, 2, 5, -5, -4, -3, -1]]
    np.random.seed(3)  # noqa: NPY002 (the same global state as lingam_bootstrap)
    ours = DirectLiNGAM().bootstrap(X, 4)
    assert_same_bootstrap(ours, lingam_bootstrap(X, 4, 3))


@pytest.mark.slow  # over 10 s; `make test-slow` (and CI) runs it
def test_bootstrap_of_every_hammer_column_matches_lingams_fits(hammer_data):
    """All varying columns: each resample's adjacency equals lingam's fit of that resample."""
    result = DirectLiNGAM().bootstrap(hammer_data, 2, random_state=5)
    for rows, adjacency in zip(result.resampled_indices_, result.adjacency_matrices_, strict=True):
        reference = lingam_fit(hammer_data[rows])
        np.testing.assert_allclose(adjacency, reference.adjacency_matrix_, rtol=0, atol=1e-8)


def test_bootstrap_rejects_a_bad_count():
    X = random_linear_sem(3, 200, 0, "uniform").data
    for bad in (0, -1, 2.5, True):
        with pytest.raises(ValueError, match="n_sampling"):
            DirectLiNGAM().bootstrap(X, bad)
