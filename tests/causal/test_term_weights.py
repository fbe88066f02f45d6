"""The causal weights of each reward term beside the total's, on a task whose answer is known."""

import json

import numpy as np
import pytest

from cac_explain.causal import ColumnLayout, causal_weights
from cac_explain.causal.step import causal_step_record
from cac_explain.causal.terms import check_term_settings
from cac_explain.causal.uncertainty import bootstrap_causal_weights, grouped_effects

NAMES = ("regime", "o1", "o2", "o3")
SETTINGS = dict(method="directlingam", prior="sink", bootstrap=40, level=0.9, random_state=[0, 1])


def planted_task(n: int = 3000, seed: int = 0):
    """Term A moves with action 0 only where the regime variable is positive, term B with action
    1 everywhere; action 2 moves nothing; reward = A + B. Each term has its own non-Gaussian
    noise."""
    rng = np.random.default_rng(seed)
    observations = rng.laplace(size=(n, len(NAMES)))
    actions = rng.uniform(-1.0, 1.0, size=(n, 3))
    in_regime = observations[:, 0] > 0
    term_a = np.where(in_regime, 2.0 * actions[:, 0], 0.0) + rng.laplace(scale=0.2, size=n)
    term_b = 1.5 * actions[:, 1] + 0.5 * observations[:, 2] + rng.exponential(0.3, size=n)
    return observations, actions, term_a + term_b, {"A": term_a, "B": term_b}


def assert_each_term_finds_its_dimension(record: dict, dimension: dict[str, int]) -> None:
    for name, own in dimension.items():
        term = record["terms"][name]
        weights = np.array(term["weights"])
        lo, hi = np.array(term["weights_lo"]), np.array(term["weights_hi"])
        assert int(np.argmax(weights)) == own, (name, weights)
        others = [d for d in dimension.values() if d != own]
        # The term's own dimension lies above the other term's, interval against interval.
        assert all(lo[own] > hi[other] for other in others), (name, lo, hi)


def test_each_term_finds_its_own_action_and_the_total_shows_both():
    observations, actions, rewards, terms = planted_task()
    record, _ = causal_step_record(observations, actions, rewards, NAMES, **SETTINGS, terms=terms)
    assert_each_term_finds_its_dimension(record, {"A": 0, "B": 1})
    weights, lo, hi = (np.array(record[key]) for key in ("weights", "weights_lo", "weights_hi"))
    assert lo[0] > hi[2] and lo[1] > hi[2], (lo, hi)
    assert min(weights[0], weights[1]) > weights[2]
    # A's effect is 2 a0 in half the states: its linear row over a0 is about 1; B's is 1.5 a1.
    a_row, b_row = (np.array(record["terms"][name]["action_coefficients"]) for name in "AB")
    assert a_row[0] == pytest.approx(1.0, abs=0.1) and abs(a_row[1]) < 0.05
    assert b_row[1] == pytest.approx(1.5, abs=0.05) and abs(b_row[0]) < 0.05
    # The terms are independent and add up: each share is var(term) / var(reward), and they sum
    # to about 1.
    shares = {name: record["terms"][name]["variance_share"] for name in "AB"}
    for name, term in terms.items():
        assert shares[name] == pytest.approx(term.var() / rewards.var(), abs=0.03)
        share = record["terms"][name]
        assert share["variance_share_lo"] <= shares[name] <= share["variance_share_hi"]
    assert sum(shares.values()) == pytest.approx(1.0, abs=0.05)
    json.dumps(record, allow_nan=False)


def test_the_same_assertions_fail_on_swapped_terms():
    observations, actions, rewards, terms = planted_task()
    swapped = {"A": terms["B"], "B": terms["A"]}
    record, _ = causal_step_record(observations, actions, rewards, NAMES, **SETTINGS, terms=swapped)
    with pytest.raises(AssertionError):
        assert_each_term_finds_its_dimension(record, {"A": 0, "B": 1})


@pytest.mark.parametrize("prior", ["sink", "order"])
def test_a_term_equal_to_the_reward_is_fitted_as_the_total_on_the_same_resamples(prior):
    observations, actions, rewards, _ = planted_task(n=1500, seed=1)
    settings = {**SETTINGS, "prior": prior, "bootstrap": 15}
    record, _ = causal_step_record(
        observations, actions, rewards, NAMES, **settings, terms={"reward": rewards}
    )
    term = record["terms"]["reward"]
    # Same columns, order and algorithm: the total's row to rounding; same resamples: the
    # total's intervals (other resamples would give other percentiles).
    for key in ("action_coefficients", "weights"):
        for suffix in ("", "_lo", "_hi"):
            np.testing.assert_allclose(term[key + suffix], record[key + suffix], atol=1e-9)
    assert term["variance_share"] == pytest.approx(1.0)
    assert term["n_failed_resamples"] == record["n_failed_resamples"] == 0


def mixed_task(n: int, rng: np.random.Generator, n_observations: int = 20):
    """Observations that mix one another (so lasso paths drop predictors now and then) and two
    terms that depend on them and on one action each, nonlinearly."""
    z = rng.laplace(size=(n, n_observations))
    mixing = np.eye(n_observations) + rng.uniform(-0.8, 0.8, size=(n_observations,) * 2)
    observations = z @ mixing
    actions = rng.uniform(-1.0, 1.0, size=(n, 3))
    terms = {
        "a": 0.3 * observations @ rng.normal(size=n_observations)
        + np.tanh(2.0 * actions[:, 0])
        + rng.laplace(scale=1.0, size=n),
        "b": 0.3 * observations @ rng.normal(size=n_observations)
        + actions[:, 1] ** 3
        + rng.exponential(1.0, size=n),
    }
    return observations, actions, terms


def test_each_term_is_fitted_as_a_causal_step_with_it_for_reward():
    """The terms' lasso paths, all run together, are the total's estimator (sklearn's LARS, one
    problem at a time): on designs whose paths drop predictors (22 of the 216 here), every term's
    row and intervals equal those of a causal step with that term in the reward's place."""
    names = [f"o{k}" for k in range(20)]
    keys = [
        key + suffix for key in ("action_coefficients", "weights") for suffix in ("", "_lo", "_hi")
    ]
    for seed in range(12):
        observations, actions, terms = mixed_task(600, np.random.default_rng(seed))
        settings = {**SETTINGS, "bootstrap": 8, "random_state": seed}
        rewards = terms["a"] + terms["b"]
        record, _ = causal_step_record(
            observations, actions, rewards, names, **settings, terms=terms
        )
        for name, term in terms.items():
            alone, _ = causal_step_record(observations, actions, term, names, **settings)
            for key in keys:
                np.testing.assert_allclose(record["terms"][name][key], alone[key], atol=1e-9)


def test_terms_leave_the_total_as_it_is():
    observations, actions, rewards, terms = planted_task(n=1500, seed=2)
    without, _ = causal_step_record(observations, actions, rewards, NAMES, **SETTINGS)
    assert "terms" not in without
    # The record the step gave before terms: the total's fit, its bootstrap, its effects.
    layout = ColumnLayout(len(NAMES), 3)
    data = layout.stack(observations, actions, rewards)
    fit = causal_weights(data, layout, reward_as_sink=True)
    resamples = bootstrap_causal_weights(
        data, layout, 40, reward_as_sink=True, level=0.9, random_state=[0, 1]
    )
    effects = grouped_effects(
        observations, rewards, NAMES, fit.observation_coefficients,
        resamples.observation_coefficients, 0.9,
    )  # fmt: skip
    expected = {
        **fit.to_record(),
        **resamples.to_record(),
        "effects": [effect.to_record() for effect in effects],
    }
    assert without.keys() == expected.keys()
    assert {**without, "seconds": 0} == {**expected, "seconds": 0}
    # With terms the total's fields, its bootstrap intervals among them, are bit-identical.
    with_terms, _ = causal_step_record(
        observations, actions, rewards, NAMES, **SETTINGS, terms=terms
    )
    assert with_terms.pop("terms").keys() == {"A", "B"}
    assert {**with_terms, "seconds": 0} == {**without, "seconds": 0}


def test_a_constant_or_nan_term_is_a_recorded_fallback_and_the_others_are_untouched():
    observations, actions, rewards, terms = planted_task(n=1500, seed=3)
    broken = terms["A"].copy()
    broken[[10, 20]] = [np.nan, np.inf]
    record, result = causal_step_record(
        observations, actions, rewards, NAMES, **SETTINGS,
        terms={**terms, "constant": np.full(len(rewards), 0.7), "broken": broken},
    )  # fmt: skip
    json.dumps(record, allow_nan=False)
    assert not result.is_fallback
    constant, nan = record["terms"]["constant"], record["terms"]["broken"]
    assert constant["fallback_reason"] == "the term is constant over the sample"
    assert constant["variance_share"] == 0.0  # explains none of the reward's variance
    assert nan["fallback_reason"] == "2 of 1500 values of the term are NaN or inf"
    assert nan["variance_share"] is None
    for fallback in (constant, nan):
        assert fallback["weights"] is None and fallback["action_coefficients"] is None
        assert fallback["weights_lo"] is None and fallback["variance_share_lo"] is None
    alone, _ = causal_step_record(observations, actions, rewards, NAMES, **SETTINGS, terms=terms)
    assert record["terms"]["A"] == alone["terms"]["A"]
    assert record["terms"]["B"] == alone["terms"]["B"]


def test_terms_fall_back_with_the_total():
    observations, actions, rewards, terms = planted_task(n=500, seed=4)
    record, result = causal_step_record(
        observations, actions, np.zeros_like(rewards), NAMES, **SETTINGS, terms=terms
    )
    assert result.fallback_reason == "the reward is constant over the sample"
    for term in record["terms"].values():
        assert term["fallback_reason"] == (
            "no fit of the total to share (the reward is constant over the sample)"
        )
        assert term["weights"] is None


def test_terms_without_bootstrap_have_no_intervals():
    observations, actions, rewards, terms = planted_task(n=1500, seed=5)
    record, _ = causal_step_record(
        observations, actions, rewards, NAMES, **{**SETTINGS, "bootstrap": 0}, terms=terms
    )
    for term in record["terms"].values():
        assert term["weights"] is not None and term["fallback_reason"] is None
        assert term["weights_lo"] is None and term["variance_share_hi"] is None


@pytest.mark.parametrize(
    "method, prior", [("directlingam", "raw"), ("ace", "sink"), ("dagma", "sink")]
)
def test_terms_are_refused_where_no_fit_can_be_shared(method, prior):
    with pytest.raises(ValueError, match="reward-term weights need"):
        check_term_settings(method, prior)
    observations, actions, rewards, terms = planted_task(n=300, seed=6)
    settings = {**SETTINGS, "method": method, "prior": prior}
    with pytest.raises(ValueError, match="reward-term weights need"):
        causal_step_record(observations, actions, rewards, NAMES, **settings, terms=terms)


def test_a_term_of_the_wrong_length_is_an_error():
    observations, actions, rewards, terms = planted_task(n=300, seed=7)
    with pytest.raises(ValueError, match="has 299 values for 300 transitions"):
        causal_step_record(
            observations, actions, rewards, NAMES, **SETTINGS, terms={"A": terms["A"][1:]}
        )
