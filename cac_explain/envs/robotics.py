"""Gymnasium-Robotics: Fetch, Franka Kitchen and the Adroit hand, dict observations flattened."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from cac_explain.envs.base import (
    REWARD_COMPONENTS_KEY,
    SUCCESS_KEY,
    PhysicsState,
    RewardType,
    Task,
    actuator_names,
    joint_position_names,
    joint_velocity_names,
    use_headless_gl,
)

SUITE = "robotics"

FETCH_IDS = ("FetchReach-v4", "FetchPush-v4", "FetchSlide-v4", "FetchPickAndPlace-v4")
ADROIT_IDS = ("AdroitHandDoor-v1", "AdroitHandHammer-v1", "AdroitHandPen-v1",
              "AdroitHandRelocate-v1")  # fmt: skip
KITCHEN_ID = "FrankaKitchen-v1"

LISTED_IDS: tuple[str, ...] = (
    *FETCH_IDS,
    *(env_id.replace("-v", "Dense-v") for env_id in FETCH_IDS),
    KITCHEN_ID,
    *ADROIT_IDS,
    *(env_id.replace("-v", "Sparse-v") for env_id in ADROIT_IDS),
)

# Dict observations are flattened in this order (GoalEnv convention).
GOAL_KEYS = ("observation", "achieved_goal", "desired_goal")

FETCH_ACTION_NAMES = ("end-effector dx", "end-effector dy", "end-effector dz", "gripper command")


def task_ids() -> list[str]:
    return [f"{SUITE}/{env_id}" for env_id in LISTED_IDS]


def _xyz(label: str) -> list[str]:
    return [f"{label} {axis}" for axis in "xyz"]


def _fetch_observation_names(has_object: bool) -> list[str]:
    # MujocoFetchEnv._get_obs; without an object the object entries are empty.
    names = _xyz("gripper")
    if has_object:
        names += _xyz("object") + _xyz("object relative to gripper")
    names += ["left finger opening", "right finger opening"]
    if has_object:
        names += [f"object {angle}" for angle in ("roll", "pitch", "yaw")]
        names += [f"object {axis}" for axis in ("vx", "vy", "vz")]
        names += [f"object {axis}" for axis in ("wx", "wy", "wz")]
    names += [f"gripper {axis}" for axis in ("vx", "vy", "vz")]
    names += ["left finger velocity", "right finger velocity"]
    return names + _xyz("achieved goal") + _xyz("desired goal")


def _adroit_door(model: Any) -> list[str]:
    return [
        *joint_position_names(model)[1:-2],
        "latch",
        "door hinge",
        *_xyz("palm"),
        *_xyz("handle"),
        *_xyz("palm to handle"),
        "door open flag",
    ]


def _adroit_hammer(model: Any) -> list[str]:
    return (
        joint_position_names(model)[:-6]
        + joint_velocity_names(model)[-6:]
        + _xyz("palm")
        + _xyz("hammer")
        + [f"hammer {angle}" for angle in ("roll", "pitch", "yaw")]
        + _xyz("nail target")
        + ["nail impact"]
    )


def _adroit_pen(model: Any) -> list[str]:
    return (
        joint_position_names(model)[:-6]
        + _xyz("pen")
        + [f"pen {axis}" for axis in ("vx", "vy", "vz", "wx", "wy", "wz")]
        + _xyz("pen direction")
        + _xyz("desired pen direction")
        + _xyz("pen minus desired position")
        + _xyz("pen minus desired direction")
    )


def _adroit_relocate(model: Any) -> list[str]:
    return (
        joint_position_names(model)[:-6]
        + _xyz("palm to ball")
        + _xyz("palm to target")
        + _xyz("ball to target")
    )


# Written from each env's `_get_obs` in gymnasium_robotics/envs/adroit_hand/adroit_<name>.py.
ADROIT_LAYOUTS: dict[str, Callable[[Any], list[str]]] = {
    "Door": _adroit_door,
    "Hammer": _adroit_hammer,
    "Pen": _adroit_pen,
    "Relocate": _adroit_relocate,
}


def _kitchen_goal_tasks(env: Any) -> list[str]:
    """The goal's tasks in OBS_ELEMENT_INDICES order (the env keeps them in a set)."""
    from gymnasium_robotics.envs.franka_kitchen.kitchen_env import OBS_ELEMENT_INDICES

    return [task for task in OBS_ELEMENT_INDICES if task in env.goal]


def _kitchen_observation_names(env: Any) -> list[str]:
    # KitchenEnv._get_obs: robot qpos (9) and qvel (9), then the objects' qpos and qvel.
    model = env.model
    positions, velocities = joint_position_names(model), joint_velocity_names(model)
    names = positions[:9] + velocities[:9] + positions[9:] + velocities[9:]
    for key in ("achieved", "desired"):
        for task in _kitchen_goal_tasks(env):
            size = len(env.goal[task])
            names += [f"{key} {task}[{i}]" for i in range(size)] if size > 1 else [f"{key} {task}"]
    return names


class RoboticsTask(Task):
    """A Gymnasium-Robotics env; goal-conditioned dict observations become one flat vector."""

    def __init__(self, env_id: str, *, seed: int | None, render: bool) -> None:
        import gymnasium as gym
        import gymnasium_robotics

        gym.register_envs(gymnasium_robotics)
        if render:
            use_headless_gl()
        self._env = gym.make(env_id, render_mode="rgb_array" if render else None)
        self._env_id = env_id
        inner = self._env.unwrapped
        family = env_id.split("-")[0]
        if env_id.startswith("Fetch"):
            observation_names = _fetch_observation_names(inner.has_object)
            action_names: list[str] = list(FETCH_ACTION_NAMES)
            reward_type: RewardType = "dense" if "Dense" in env_id else "sparse"
        elif env_id == KITCHEN_ID:
            observation_names = _kitchen_observation_names(inner)
            action_names = actuator_names(inner.model)
            reward_type = "sparse"
        else:
            object_name = family.removeprefix("AdroitHand").removesuffix("Sparse")
            observation_names = ADROIT_LAYOUTS[object_name](inner.model)
            action_names = actuator_names(inner.model)
            reward_type = "sparse" if family.endswith("Sparse") else "dense"
        super().__init__(
            task_id=f"{SUITE}/{env_id}",
            suite=SUITE,
            observation_names=observation_names,
            action_names=action_names,
            action_low=self._env.action_space.low,
            action_high=self._env.action_space.high,
            has_success=True,
            reward_type=reward_type,
            max_episode_steps=self._env.spec.max_episode_steps,
            seed=seed,
            render=render,
        )

    @property
    def model(self) -> Any:
        return self._env.unwrapped.model

    @property
    def data(self) -> Any:
        return self._env.unwrapped.data

    def _reset_suite(self, seed: int | None) -> tuple[np.ndarray, dict[str, Any]]:
        observation, info = self._env.reset(seed=seed)
        return self._flatten(observation), dict(info)

    def _step_suite(
        self, action: np.ndarray
    ) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        action = action.astype(self._env.action_space.dtype)
        observation, reward, terminated, truncated, suite_info = self._env.step(action)
        info = dict(suite_info)
        if self._env_id == KITCHEN_ID:
            completed = set(suite_info["step_task_completions"])
            info[SUCCESS_KEY] = not suite_info["tasks_to_complete"]
            info[REWARD_COMPONENTS_KEY] = {
                f"completed {task}": float(task in completed)
                for task in _kitchen_goal_tasks(self._env.unwrapped)
            }
        else:
            # Fetch reports "is_success", Adroit "success".
            info[SUCCESS_KEY] = suite_info.get("is_success", suite_info.get("success"))
        return self._flatten(observation), float(reward), terminated, truncated, info

    def _render_suite(self) -> np.ndarray:
        return self._env.render()

    def _state_extras(self) -> dict[str, np.ndarray | None]:
        if self._env_id.startswith("Fetch"):
            return {"goal": np.asarray(self._env.unwrapped.goal, dtype=np.float64).copy()}
        return {}

    def _restore_extras(self, state: PhysicsState) -> np.ndarray:
        inner = self._env.unwrapped
        if self._env_id.startswith("Fetch"):
            inner.goal = np.asarray(state.goal, dtype=np.float64).copy()
            return self._flatten(inner._get_obs())
        if self._env_id == KITCHEN_ID:
            # The kitchen adds fresh observation noise on every read (as in the suite).
            return self._flatten(inner._get_obs(inner.robot_env._get_obs()))
        return inner._get_obs()

    def _flatten(self, observation: Any) -> np.ndarray:
        if not isinstance(observation, dict):
            return np.asarray(observation, dtype=np.float64).reshape(-1)
        parts = []
        for key in GOAL_KEYS:
            value = observation[key]
            if isinstance(value, dict):
                value = np.concatenate(
                    [np.ravel(value[task]) for task in _kitchen_goal_tasks(self._env.unwrapped)]
                )
            parts.append(np.asarray(value, dtype=np.float64).reshape(-1))
        return np.concatenate(parts)

    def close(self) -> None:
        self._env.close()


def make(name: str, *, seed: int | None, render: bool) -> RoboticsTask:
    if name not in LISTED_IDS:
        raise KeyError(name)
    return RoboticsTask(name, seed=seed, render=render)
