"""DeepMind Control tasks: flattened, named, rescaled, reproducible and restorable."""

from __future__ import annotations

import numpy as np
import pytest

from cac_explain.envs import make, task_spec

REPRESENTATIVE = (
    "dmc/cheetah-run",
    "dmc/walker-walk",
    "dmc/quadruped-run",
    "dmc/cartpole-swingup",
    "dmc/humanoid-run",
    "dmc/finger-turn_hard",
    "dmc/reacher-hard",
    "dmc/hopper-hop",
)


@pytest.mark.parametrize("task_id", REPRESENTATIVE)
def test_builds_steps_and_names_every_dimension(task_id: str) -> None:
    task = make(task_id, seed=0)
    observation, _ = task.reset()
    assert observation.dtype == np.float32
    assert observation.shape == task.observation_space.shape == (len(task.observation_names),)
    assert task.action_space.shape == (len(task.action_names),)
    assert len(set(task.observation_names)) == len(task.observation_names)
    assert not any("[" in name for name in task.observation_names), task.observation_names
    for _ in range(3):
        observation, reward, _, _, info = task.step(task.action_space.sample())
    assert np.isfinite(observation).all() and np.isfinite(reward)
    assert info["reward_components"] == {} and "success" not in info
    assert task.max_episode_steps == 1000
    assert task_spec(task_id) == task.task_spec


def test_names_follow_the_physics() -> None:
    task = make("dmc/cheetah-run")
    assert task.action_names == ("bthigh", "bshin", "bfoot", "fthigh", "fshin", "ffoot")
    # position is qpos[1:] (the root x is hidden), velocity is qvel
    assert task.observation_names[:2] == ("rootz", "rooty")
    assert task.observation_names[8:10] == ("rootx velocity", "rootz velocity")


def test_actions_are_rescaled_to_the_action_spec() -> None:
    task = make("dmc/quadruped-run", seed=0)
    task.reset()
    spec = task.physics.model.actuator_ctrlrange
    task.step(np.ones(12, dtype=np.float32))
    np.testing.assert_allclose(task.data.ctrl, spec[:, 1])
    task.step(-np.ones(12, dtype=np.float32))
    np.testing.assert_allclose(task.data.ctrl, spec[:, 0])


def test_same_seed_same_rollout_and_restore_is_exact() -> None:
    def rollout(seed: int) -> tuple[np.ndarray, list]:
        task = make("dmc/walker-walk", seed=seed)
        observations = [task.reset()[0]]
        rng = np.random.default_rng(0)
        states = []
        for _ in range(10):
            observations.append(task.step(rng.uniform(-1, 1, 6).astype(np.float32))[0])
            states.append(task.get_physics_state())
        restored = task.set_physics_state(states[4])
        np.testing.assert_array_equal(restored, observations[5])
        return np.stack(observations), states

    first, _ = rollout(3)
    again, _ = rollout(3)
    other, _ = rollout(4)
    np.testing.assert_array_equal(first, again)
    assert not np.array_equal(first[0], other[0])


def test_render_gives_an_rgb_frame() -> None:
    task = make("dmc/cheetah-run", seed=0, render=True)
    task.reset()
    frame = task.render()
    assert frame.dtype == np.uint8 and frame.shape == (480, 480, 3)
