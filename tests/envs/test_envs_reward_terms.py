"""Each declared reward term is what the suite's reward is made of: played in real episodes, the
terms recombine into the reward by the declared formula."""

from __future__ import annotations

import numpy as np
import pytest

from cac_explain.envs import UnknownTaskError, declared_reward_terms, make
from cac_explain.envs.gym_mujoco import V5_REWARD_CONSTANT, V5_REWARD_TERMS

STEPS = 60


def _played(task_id: str, steps: int = STEPS, seed: int = 0):
    """(terms per step, rewards) of random actions from a seeded reset."""
    task = make(task_id, seed=seed)
    try:
        terms = task.reward_terms
        assert terms is not None
        task.reset(seed=seed)
        rng = np.random.default_rng(seed)
        values, rewards = [], []
        for _ in range(steps):
            action = rng.uniform(-1, 1, task.action_space.shape).astype(np.float32)
            _, reward, terminated, truncated, info = task.step(action)
            values.append(terms.values(info))
            rewards.append(reward)
            if terminated or truncated:
                task.reset()
        return terms, np.array(values), np.array(rewards)
    finally:
        task.close()


@pytest.mark.parametrize("env_id", sorted(V5_REWARD_TERMS))
def test_the_gymnasium_terms_sum_to_the_reward(env_id):
    terms, values, rewards = _played(f"gym/{env_id}")
    assert terms.additive and terms.names == V5_REWARD_TERMS[env_id][0]
    constant = V5_REWARD_CONSTANT.get(env_id, 0.0)
    np.testing.assert_allclose(values.sum(axis=1) + constant, rewards, atol=1e-9)


def test_the_hammer_terms_make_its_reward_by_the_declared_product():
    terms, values, rewards = _played("metaworld/hammer-v3", steps=200)
    assert not terms.additive and terms.names == ("grasp_reward", "in_place_reward", "reward_quat")
    grasp, in_place, quat = values.T
    made = (2 * grasp + 6 * in_place) * quat
    # The success override (10 where the product exceeds 5) never fires under random actions.
    assert np.all(made <= 5)
    np.testing.assert_allclose(made, rewards, rtol=1e-12, atol=1e-12)
    # The terms vary over the episode, so each carries its own signal.
    assert np.all(values.std(axis=0) > 0)


@pytest.mark.parametrize(
    "task_id", ["metaworld/hammer-v3-sparse", "metaworld/reach-v3", "gym/InvertedPendulum-v5"]
)
def test_a_task_that_declares_no_terms_has_none(task_id):
    task = make(task_id, seed=0)
    try:
        assert task.reward_terms is None
    finally:
        task.close()


@pytest.mark.parametrize(
    "task_id", ["metaworld/hammer-v3", "metaworld/hammer-v3-sparse", "metaworld/reach-v3",
                "gym/HalfCheetah-v5", "dmc/cheetah-run"],
)  # fmt: skip
def test_the_suite_tables_declare_what_the_built_task_declares(task_id):
    """`declared_reward_terms` reads the suite's table without building the task (the server
    asks it before any simulator may load): the same declaration the task gives once built."""
    task = make(task_id)
    try:
        built = task.reward_terms
    finally:
        task.close()
    declared = declared_reward_terms(task_id)
    assert (declared is None) == (built is None)
    if built is not None:
        assert declared.to_record() == built.to_record()


def test_an_unknown_suite_has_no_declaration_to_read():
    with pytest.raises(UnknownTaskError):
        declared_reward_terms("nope/task-v0")
