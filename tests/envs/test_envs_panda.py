"""panda-gym (PyBullet) tasks: flat and named, seeded end to end, restorable, drawn on the CPU."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from cac_explain.envs import (
    REWARD_COMPONENTS_KEY,
    SUCCESS_KEY,
    PhysicsState,
    UnknownTaskError,
    make,
    task_spec,
)
from cac_explain.envs.panda import LISTED_IDS

EE = ("end-effector x", "end-effector y", "end-effector z")
EE_VELOCITY = ("end-effector vx", "end-effector vy", "end-effector vz")


@pytest.mark.parametrize("env_id", LISTED_IDS)
def test_every_task_builds_steps_and_names_every_dimension(env_id: str) -> None:
    task = make(f"panda/{env_id}", seed=0)
    assert task.simulator == "pybullet" and task.model is None and task.data is None
    observation, _ = task.reset()
    assert observation.dtype == np.float32
    assert observation.shape == task.observation_space.shape == (len(task.observation_names),)
    assert task.action_space.shape == (len(task.action_names),)
    assert task.action_space.shape == task.unwrapped._env.action_space.shape
    assert np.all(task.action_space.low == -1) and np.all(task.action_space.high == 1)
    assert len(set(task.observation_names)) == len(task.observation_names)
    assert task.observation_names[:6] == EE + EE_VELOCITY
    _, reward, _, _, info = task.step(task.action_space.sample())
    assert isinstance(info[SUCCESS_KEY], bool)
    distance = info[REWARD_COMPONENTS_KEY]["goal_distance"]
    if task.reward_type == "dense":
        assert "Dense" in env_id and reward == pytest.approx(-distance, rel=1e-5)
    else:
        assert reward == -float(not info[SUCCESS_KEY])
    assert task.max_episode_steps == (100 if "Stack" in env_id else 50)
    assert task_spec(task.task_id) == task.task_spec
    task.close()


def test_actions_and_observations_follow_the_suite_code() -> None:
    push = make("panda/PandaPush-v3")  # block_gripper=True: no gripper action, no fingers width
    assert push.action_names == ("end-effector dx", "end-effector dy", "end-effector dz")
    assert push.observation_names[6:12] == (
        "object x", "object y", "object z", "object roll", "object pitch", "object yaw",
    )  # fmt: skip
    assert push.observation_names[-6:] == (
        "achieved goal x", "achieved goal y", "achieved goal z",
        "desired goal x", "desired goal y", "desired goal z",
    )  # fmt: skip
    pick = make("panda/PandaPickAndPlaceJoints-v3")
    assert pick.action_names[0] == "panda_joint1 change" and len(pick.action_names) == 8
    assert pick.action_names[-1] == "fingers width change"
    assert pick.observation_names[6] == "fingers width"
    flip = make("panda/PandaFlip-v3")
    assert flip.observation_names[10:14] == ("object qx", "object qy", "object qz", "object qw")
    assert flip.observation_names[-1] == "desired goal qw"
    stack = make("panda/PandaStack-v3")
    assert (
        stack.observation_names[7] == "object 1 x" and stack.observation_names[19] == "object 2 x"
    )
    assert stack.observation_names[-1] == "desired goal object 2 z"
    for task in (push, pick, flip, stack):
        task.close()


def test_flattening_matches_the_suite_dict() -> None:
    task = make("panda/PandaStack-v3", seed=1)
    observation, _ = task.reset()
    suite = task.unwrapped._env.unwrapped._get_obs()
    expected = np.concatenate([suite["observation"], suite["achieved_goal"], suite["desired_goal"]])
    np.testing.assert_array_equal(observation, expected)
    task.close()


def _rollout(task_id: str, seed: int, episodes: int = 2, steps: int = 6) -> np.ndarray:
    task = make(task_id, seed=seed)
    rng = np.random.default_rng(0)
    observations = []
    for _ in range(episodes):  # later resets take no seed: they must be seeded all the same
        observations.append(task.reset()[0])
        for _ in range(steps):
            action = rng.uniform(-1, 1, task.action_space.shape).astype(np.float32)
            observations.append(task.step(action)[0])
    task.close()
    return np.stack(observations)


@pytest.mark.parametrize("task_id", ["panda/PandaPush-v3", "panda/PandaFlip-v3"])
def test_same_seed_same_rollout_other_seed_other_rollout(task_id: str) -> None:
    first = _rollout(task_id, seed=5)
    np.testing.assert_array_equal(first, _rollout(task_id, seed=5))
    assert not np.array_equal(first[0], _rollout(task_id, seed=6)[0])
    assert not np.array_equal(first[0], first[7]), "each episode draws a new goal and object"


def test_reset_with_seed_reproduces_the_flip_goal() -> None:
    # Flip's goal rotation comes from SciPy's global RNG in the suite; here from the seed.
    task = make("panda/PandaFlip-v3")
    first, _ = task.reset(seed=3)
    Rotation.random()  # moves SciPy's global generator on
    again, _ = task.reset(seed=3)
    np.testing.assert_array_equal(first, again)
    task.close()


def test_restoring_a_recorded_state_reproduces_the_observation() -> None:
    task = make("panda/PandaPickAndPlace-v3", seed=2)
    task.reset()
    rng = np.random.default_rng(2)
    recorded = []
    for _ in range(8):
        observation, *_ = task.step(rng.uniform(-1, 1, 4).astype(np.float32))
        recorded.append((task.get_physics_state(), observation))
    state, expected = recorded[3]
    assert state.goal is not None and state.goal.shape == (3,)
    task.reset()  # another goal and object placement
    restored = task.set_physics_state(PhysicsState.from_dict(state.to_dict()))
    # Bodies, joints and goals come back exactly; the end-effector (a link frame PyBullet caches
    # from the last substep) to within one 2 ms substep.
    np.testing.assert_array_equal(restored[6:], expected[6:])
    np.testing.assert_allclose(restored[:3], expected[:3], atol=0.01)
    np.testing.assert_allclose(restored[3:6], expected[3:6], atol=0.05)
    restored_state = task.get_physics_state()  # PyBullet renormalises base quaternions
    np.testing.assert_allclose(restored_state.qpos, state.qpos, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(restored_state.qvel, state.qvel)
    with pytest.raises(ValueError, match="qpos"):
        task.set_physics_state(make("panda/PandaReach-v3").get_physics_state())
    task.close()


def test_success_is_reported_and_ends_the_episode() -> None:
    task = make("panda/PandaReach-v3", seed=0)
    observation, _ = task.reset()
    for _ in range(task.max_episode_steps):
        # The end-effector moves 5 cm per unit action: head straight for the goal.
        action = np.clip((observation[-3:] - observation[:3]) / 0.05, -1, 1).astype(np.float32)
        observation, reward, terminated, truncated, info = task.step(action)
        if terminated or truncated:
            break
    assert terminated and info[SUCCESS_KEY] and reward == 0.0
    task.close()


def test_frames_come_from_the_tiny_renderer() -> None:
    task = make("panda/PandaPush-v3", seed=0, render=True)
    task.reset()
    frame = task.render_frame(64, 48)
    assert frame.dtype == np.uint8 and frame.shape == (48, 64, 3) and frame.std() > 0
    assert task.render().shape == (480, 720, 3)
    task.close()


def test_building_a_task_prints_nothing_on_stdout(capfd: pytest.CaptureFixture[str]) -> None:
    task = make("panda/PandaReach-v3", seed=0)
    task.reset()
    task.close()
    captured = capfd.readouterr()
    assert captured.out == ""


@pytest.mark.parametrize(
    ("task_id", "expected"),
    [
        ("panda/PandaPush-v2", "panda/PandaPush-v3"),
        ("panda/PandaPickandPlace-v3", "panda/PandaPickAndPlace-v3"),
        ("PandaSlideDense-v3", "panda/PandaSlideDense-v3"),
    ],
)
def test_unknown_panda_id_suggests_the_closest(task_id: str, expected: str) -> None:
    with pytest.raises(UnknownTaskError) as error:
        make(task_id)
    assert expected in error.value.suggestions and task_id in str(error.value)


@pytest.mark.slow
def test_a_short_training_run_on_a_panda_task(tmp_path: Path) -> None:
    from cac_explain import open_run
    from cac_explain.training import Trainer, preset_config

    config = preset_config(
        "paper", task_id="panda/PandaPickAndPlaceDense-v3", algo="cac", total_steps=300,
        learning_starts=100, random_steps=100, causal_interval=150, causal_samples=150,
        eval_every=300,
        eval_episodes=1, checkpoint_every=300, train_log_every=100,
        agent={"hidden_sizes": [32, 32], "batch_size": 32},
    )  # fmt: skip
    assert Trainer(config, tmp_path / "run").run().steps == 300
    run = open_run(tmp_path / "run")
    assert run.action_names[-1] == "fingers width change"
    assert "success_rate" in run.metrics and [step for step, _ in run.checkpoints] == [300]
