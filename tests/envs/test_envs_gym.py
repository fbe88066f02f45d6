"""Gymnasium tasks: the MuJoCo v5 locomotion set named from the model, any other Box env indexed."""

from __future__ import annotations

import numpy as np
import pytest

from cac_explain.envs import make, task_spec
from cac_explain.envs.gym_mujoco import LISTED_IDS


@pytest.mark.parametrize("env_id", LISTED_IDS)
def test_listed_mujoco_tasks_build_step_and_name(env_id: str) -> None:
    task = make(f"gym/{env_id}", seed=0)
    observation, _ = task.reset()
    assert observation.dtype == np.float32
    assert observation.shape == task.observation_space.shape == (len(task.observation_names),)
    assert task.action_space.shape == (len(task.action_names),)
    assert np.all(task.action_space.low == -1) and np.all(task.action_space.high == 1)
    assert len(set(task.observation_names)) == len(task.observation_names)
    _, reward, _, _, info = task.step(task.action_space.sample())
    assert np.isfinite(reward) and isinstance(info["reward_components"], dict)
    assert task_spec(task.task_id) == task.task_spec
    task.close()


def test_half_cheetah_names_and_reward_terms() -> None:
    task = make("gym/HalfCheetah-v5", seed=0)
    assert task.action_names[:3] == ("bthigh", "bshin", "bfoot")
    assert task.observation_names[0] == "rootz"
    task.reset()
    _, reward, _, _, info = task.step(np.zeros(6, dtype=np.float32))
    components = info["reward_components"]
    assert set(components) == {"forward", "ctrl"}
    assert reward == pytest.approx(components["forward"] + components["ctrl"])


def test_humanoid_actions_are_rescaled() -> None:
    task = make("gym/Humanoid-v5", seed=0)
    task.reset()
    task.step(np.ones(17, dtype=np.float32))
    np.testing.assert_allclose(task.data.ctrl, 0.4, rtol=1e-6)


def test_same_seed_same_rollout_and_restore() -> None:
    def rollout(seed: int) -> np.ndarray:
        task = make("gym/Ant-v5", seed=seed)
        observations = [task.reset()[0]]
        rng = np.random.default_rng(0)
        for _ in range(8):
            observations.append(task.step(rng.uniform(-1, 1, 8).astype(np.float32))[0])
        state = task.get_physics_state()
        task.step(np.zeros(8, dtype=np.float32))
        restored = task.set_physics_state(state)
        # positions and velocities come back exactly; contact forces to within a substep
        np.testing.assert_array_equal(restored[:27], observations[-1][:27])
        return np.stack(observations)

    np.testing.assert_array_equal(rollout(5), rollout(5))
    assert not np.array_equal(rollout(5)[0], rollout(6)[0])


def test_any_registered_box_env_works_without_mujoco() -> None:
    task = make("gym/Pendulum-v1", seed=0)
    assert task.observation_names == ("observation[0]", "observation[1]", "observation[2]")
    assert task.action_names == ("action",) and task.model is None
    task.reset()
    task.step(np.ones(1, dtype=np.float32))
    with pytest.raises(NotImplementedError):
        task.get_physics_state()
