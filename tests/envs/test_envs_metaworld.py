"""Every Meta-World v3 task builds, resets, steps and is named; hammer-v3 replays and reseeds."""

from __future__ import annotations

import numpy as np
import pytest

from cac_explain.envs import REWARD_COMPONENTS_KEY, SUCCESS_KEY, PhysicsState, make, task_spec
from cac_explain.envs.metaworld import REWARD_COMPONENT_NAMES, TASK_NAMES


def _rollout(task_id: str, seed: int, steps: int) -> tuple[list[np.ndarray], list[float]]:
    task = make(task_id, seed=seed)
    observation, _ = task.reset()
    actions = np.random.default_rng(seed).uniform(-1, 1, size=(steps, 4)).astype(np.float32)
    observations, rewards = [observation], []
    for action in actions:
        observation, reward, *_ = task.step(action)
        observations.append(observation)
        rewards.append(reward)
    task.close()
    return observations, rewards


@pytest.mark.parametrize("name", TASK_NAMES)
def test_every_task_builds_steps_and_is_named(name: str) -> None:
    task = make(f"metaworld/{name}", seed=0)
    observation, _ = task.reset()
    assert observation.dtype == np.float32 and observation.shape == (39,)
    assert task.observation_space.shape == (39,) and len(task.observation_names) == 39
    assert task.action_space.shape == (4,) and len(task.action_names) == 4
    assert np.all(task.action_space.low == -1) and np.all(task.action_space.high == 1)
    assert task.max_episode_steps == 500
    for _ in range(3):
        observation, reward, terminated, truncated, info = task.step(task.action_space.sample())
    assert observation.dtype == np.float32 and np.isfinite(observation).all()
    assert isinstance(info[SUCCESS_KEY], bool) and not terminated and not truncated
    assert set(REWARD_COMPONENT_NAMES) <= set(info[REWARD_COMPONENTS_KEY])
    assert np.isfinite(reward)
    assert task_spec(task.task_id) == task.task_spec
    task.close()


def test_names_spell_out_the_observation_layout() -> None:
    task = make("metaworld/hammer-v3")
    assert task.action_names == (
        "end-effector dx",
        "end-effector dy",
        "end-effector dz",
        "gripper effort",
    )
    names = task.observation_names
    assert names[:4] == ("hand x", "hand y", "hand z", "gripper opening")
    assert names[4:11] == tuple(f"object 1 {c}" for c in ("x", "y", "z", "qw", "qx", "qy", "qz"))
    assert names[18] == "previous hand x" and names[36:] == ("goal x", "goal y", "goal z")
    assert len(set(names)) == 39


def test_same_seed_same_rollout_other_seed_other_rollout() -> None:
    first_obs, first_rewards = _rollout("metaworld/hammer-v3", seed=7, steps=15)
    again_obs, again_rewards = _rollout("metaworld/hammer-v3", seed=7, steps=15)
    other_obs, _ = _rollout("metaworld/hammer-v3", seed=8, steps=15)
    np.testing.assert_array_equal(np.stack(first_obs), np.stack(again_obs))
    assert first_rewards == again_rewards
    assert not np.array_equal(first_obs[0], other_obs[0])


def test_fixed_variation_keeps_the_seeds_configuration_for_every_episode() -> None:
    from metaworld.env_dict import ALL_V3_ENVIRONMENTS_GOAL_OBSERVABLE

    task = make("metaworld/hammer-v3", seed=0)
    first, _ = task.reset()
    for reset_seed in (None, 5, 2**30):
        again, _ = task.reset(seed=reset_seed)
        np.testing.assert_array_equal(first, again)
    other, _ = make("metaworld/hammer-v3", seed=1).reset()
    assert not np.array_equal(first[4:7], other[4:7]), "seed 1 draws another hammer start"
    # The suite's own goal-observable class, as the ACE code builds it, starts there too.
    suite_env = ALL_V3_ENVIRONMENTS_GOAL_OBSERVABLE["hammer-v3-goal-observable"](seed=0)
    for _ in range(2):
        np.testing.assert_array_equal(first, suite_env.reset()[0].astype(np.float32))


def test_per_episode_variation_redraws_and_a_seeded_reset_reproduces() -> None:
    task = make("metaworld/hammer-v3", seed=3, task_variation="per-episode")
    first, _ = task.reset()
    second, _ = task.reset()
    assert not np.array_equal(first, second), "object positions are re-drawn every episode"
    reseeded, _ = task.reset(seed=3)
    np.testing.assert_array_equal(first, reseeded)


def test_an_unknown_task_variation_is_refused() -> None:
    with pytest.raises(ValueError, match="task_variation must be one of"):
        make("metaworld/hammer-v3", task_variation="sometimes")


def test_restoring_a_recorded_state_reproduces_observation_and_future() -> None:
    task = make("metaworld/hammer-v3", seed=1)
    task.reset()
    rng = np.random.default_rng(1)
    for _ in range(10):
        observation, *_ = task.step(rng.uniform(-1, 1, 4).astype(np.float32))
    state = task.get_physics_state()
    assert state.mocap_pos.shape == (1, 3) and state.mocap_quat.shape == (1, 4)
    action = rng.uniform(-1, 1, 4).astype(np.float32)
    expected_next, expected_reward, *_ = task.step(action)
    for _ in range(5):
        task.step(rng.uniform(-1, 1, 4).astype(np.float32))

    restored = task.set_physics_state(PhysicsState.from_dict(state.to_dict()))
    np.testing.assert_array_equal(restored, observation)
    next_observation, reward, *_ = task.step(action)
    np.testing.assert_allclose(next_observation, expected_next, atol=1e-5)
    assert reward == pytest.approx(expected_reward, abs=1e-4)


def test_sparse_variant_rewards_success_only() -> None:
    task = make("metaworld/hammer-v3-sparse", seed=0)
    assert task.reward_type == "sparse"
    task.reset()
    for _ in range(5):
        _, reward, _, _, info = task.step(task.action_space.sample())
        assert reward == float(info[SUCCESS_KEY])
        assert "dense_reward" in info[REWARD_COMPONENTS_KEY]


def test_render_gives_an_rgb_frame() -> None:
    task = make("metaworld/hammer-v3", seed=0, render=True)
    task.reset()
    frame = task.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.std() > 0
    task.close()


@pytest.mark.slow
def test_episode_truncates_after_500_steps() -> None:
    task = make("metaworld/reach-v3", seed=0)
    task.reset()
    for step in range(1, 501):
        _, _, terminated, truncated, _ = task.step(task.action_space.sample())
        assert not terminated
        assert truncated == (step == 500)
