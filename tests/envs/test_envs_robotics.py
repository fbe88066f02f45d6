"""Gymnasium-Robotics tasks: goal dicts flattened, success under one key, Fetch replays exactly."""

from __future__ import annotations

import numpy as np
import pytest

from cac_explain.envs import SUCCESS_KEY, make, task_spec

REPRESENTATIVE = (
    "robotics/FetchReach-v4",
    "robotics/FetchPush-v4",
    "robotics/FetchPickAndPlaceDense-v4",
    "robotics/FrankaKitchen-v1",
    "robotics/AdroitHandDoor-v1",
    "robotics/AdroitHandHammerSparse-v1",
)


@pytest.mark.parametrize("task_id", REPRESENTATIVE)
def test_builds_steps_and_names_every_dimension(task_id: str) -> None:
    task = make(task_id, seed=0)
    observation, _ = task.reset()
    assert observation.dtype == np.float32
    assert observation.shape == task.observation_space.shape == (len(task.observation_names),)
    assert task.action_space.shape == (len(task.action_names),)
    assert len(set(task.observation_names)) == len(task.observation_names)
    _, reward, _, _, info = task.step(task.action_space.sample())
    assert isinstance(info[SUCCESS_KEY], bool) and np.isfinite(reward)
    assert task_spec(task_id) == task.task_spec
    task.close()


def test_fetch_push_layout_and_sparse_reward() -> None:
    task = make("robotics/FetchPush-v4", seed=0)
    assert task.reward_type == "sparse"
    assert task.action_names[3] == "gripper command"
    assert task.observation_names[:3] == ("gripper x", "gripper y", "gripper z")
    assert task.observation_names[-6:-3] == (
        "achieved goal x",
        "achieved goal y",
        "achieved goal z",
    )
    observation, _ = task.reset()
    _, reward, _, _, info = task.step(np.zeros(4, dtype=np.float32))
    assert reward in (-1.0, 0.0) and (reward == 0.0) == info[SUCCESS_KEY]
    np.testing.assert_array_equal(
        observation[-3:], task.unwrapped._env.unwrapped.goal.astype(np.float32)
    )


def test_fetch_same_seed_same_rollout_and_restore_is_exact() -> None:
    def rollout(seed: int) -> np.ndarray:
        task = make("robotics/FetchPush-v4", seed=seed)
        observations = [task.reset()[0]]
        rng = np.random.default_rng(0)
        for _ in range(6):
            observations.append(task.step(rng.uniform(-1, 1, 4).astype(np.float32))[0])
        state = task.get_physics_state()
        assert state.goal is not None and state.mocap_pos.shape == (1, 3)
        task.reset()
        np.testing.assert_array_equal(task.set_physics_state(state), observations[-1])
        return np.stack(observations)

    np.testing.assert_array_equal(rollout(2), rollout(2))
    assert not np.array_equal(rollout(2)[0], rollout(3)[0])


def test_kitchen_goal_order_is_fixed() -> None:
    task = make("robotics/FrankaKitchen-v1", seed=0)
    assert task.observation_names[:2] == ("robot:panda0_joint1", "robot:panda0_joint2")
    # achieved and desired goals follow OBS_ELEMENT_INDICES, never the env's set order
    assert task.observation_names[59] == "achieved bottom burner[0]"
    assert task.observation_names[-1] == "desired kettle[6]"
    task.reset()
    _, _, _, _, info = task.step(np.zeros(9, dtype=np.float32))
    assert "completed kettle" in info["reward_components"]
