"""Gymnasium: `gym/<id>` for any registered id with Box spaces; MuJoCo v5 locomotion fully named."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from cac_explain.envs.base import (
    REWARD_COMPONENTS_KEY,
    PhysicsState,
    RewardTerms,
    Task,
    actuator_names,
    body_names,
    component_names,
    joint_position_names,
    joint_velocity_names,
    use_headless_gl,
)

SUITE = "gym"

# The ids `cac-explain tasks` lists; `make` accepts any registered Gymnasium id with Box spaces.
LISTED_IDS: tuple[str, ...] = (
    "HalfCheetah-v5", "Hopper-v5", "Walker2d-v5", "Ant-v5", "Humanoid-v5", "HumanoidStandup-v5",
    "Swimmer-v5", "Reacher-v5", "Pusher-v5", "InvertedPendulum-v5", "InvertedDoublePendulum-v5",
)  # fmt: skip

# The v5 MuJoCo envs whose info["reward_<term>"] entries sum to the reward (HumanoidStandup adds
# a constant 1), as each env's `step` computes it in gymnasium 1.4 envs/mujoco/<file>: the terms
# and the file. InvertedPendulum has one term, and InvertedDoublePendulum reports only its alive
# bonus beside two penalties it does not report: no terms.
V5_REWARD_TERMS: dict[str, tuple[tuple[str, ...], str]] = {
    "HalfCheetah-v5": (("forward", "ctrl"), "half_cheetah_v5.py"),
    "Hopper-v5": (("forward", "survive", "ctrl"), "hopper_v5.py"),
    "Walker2d-v5": (("forward", "survive", "ctrl"), "walker2d_v5.py"),
    "Ant-v5": (("forward", "survive", "ctrl", "contact"), "ant_v5.py"),
    "Humanoid-v5": (("forward", "survive", "ctrl", "contact"), "humanoid_v5.py"),
    "HumanoidStandup-v5": (("linup", "quadctrl", "impact"), "humanoidstandup_v5.py"),
    "Swimmer-v5": (("forward", "ctrl"), "swimmer_v5.py"),
    "Reacher-v5": (("dist", "ctrl"), "reacher_v5.py"),
    "Pusher-v5": (("dist", "near", "ctrl"), "pusher_v5.py"),
}
V5_REWARD_CONSTANT = {"HumanoidStandup-v5": 1.0}

SPATIAL_AXES = ("wx", "wy", "wz", "vx", "vy", "vz")  # MuJoCo's (rotation, translation) order
WRENCH_AXES = ("torque x", "torque y", "torque z", "force x", "force y", "force z")
INERTIA_ENTRIES = ("Ixx", "Iyy", "Izz", "Ixy", "Ixz", "Iyz", "mass*com x", "mass*com y",
                   "mass*com z", "mass")  # fmt: skip


def task_ids() -> list[str]:
    return [f"{SUITE}/{env_id}" for env_id in LISTED_IDS]


def _per_body(model: Any, label: str, entries: tuple[str, ...]) -> list[str]:
    """Names for `data.<field>[1:].flatten()`: every body but the world, entry by entry."""
    return [f"{body} {label} {entry}" for body in body_names(model)[1:] for entry in entries]


def _positions_then_velocities(env: Any) -> list[str]:
    model = env.model
    skip = _excluded_positions(env)
    return joint_position_names(model)[skip:] + joint_velocity_names(model)


# Locomotion tasks hide the root's x (planar bodies) or x and y (the rest) from the policy.
HIDDEN_ROOT_POSITIONS = {"HalfCheetah": 1, "Hopper": 1, "Walker2d": 1, "Swimmer": 2, "Ant": 2,
                         "Humanoid": 2, "HumanoidStandup": 2}  # fmt: skip


def _excluded_positions(env: Any) -> int:
    if not getattr(env, "_exclude_current_positions_from_observation", False):
        return 0
    return HIDDEN_ROOT_POSITIONS[env.spec.name]


def _ant(env: Any) -> list[str]:
    names = _positions_then_velocities(env)
    if env._include_cfrc_ext_in_observation:
        names += _per_body(env.model, "contact", WRENCH_AXES)
    return names


def _humanoid(env: Any) -> list[str]:
    model = env.model
    names = _positions_then_velocities(env)
    if env._include_cinert_in_observation:
        names += _per_body(model, "inertia", INERTIA_ENTRIES)
    if env._include_cvel_in_observation:
        names += _per_body(model, "com velocity", SPATIAL_AXES)
    if env._include_qfrc_actuator_in_observation:
        names += [f"{name} actuator force" for name in joint_velocity_names(model)[6:]]
    if env._include_cfrc_ext_in_observation:
        names += _per_body(model, "contact", WRENCH_AXES)
    return names


def _reacher(env: Any) -> list[str]:
    joints = joint_position_names(env.model)
    velocities = joint_velocity_names(env.model)
    return (
        [f"cos {joint}" for joint in joints[:2]]
        + [f"sin {joint}" for joint in joints[:2]]
        + joints[2:]
        + velocities[:2]
        + ["fingertip to target x", "fingertip to target y"]
    )


def _pusher(env: Any) -> list[str]:
    return (
        joint_position_names(env.model)[:7]
        + joint_velocity_names(env.model)[:7]
        + [f"{body} {axis}" for body in ("tips_arm", "object", "goal") for axis in "xyz"]
    )


def _inverted_double_pendulum(env: Any) -> list[str]:
    joints = joint_position_names(env.model)
    return (
        joints[:1]
        + [f"sin {joint}" for joint in joints[1:]]
        + [f"cos {joint}" for joint in joints[1:]]
        + joint_velocity_names(env.model)
        + [f"{joints[0]} constraint force"]
    )


# Written from each env's `_get_obs` in gymnasium/envs/mujoco/<name>_v5.py.
OBSERVATION_LAYOUTS: dict[str, Callable[[Any], list[str]]] = {
    "HalfCheetah": _positions_then_velocities,
    "Hopper": _positions_then_velocities,
    "Walker2d": _positions_then_velocities,
    "Swimmer": _positions_then_velocities,
    "InvertedPendulum": _positions_then_velocities,
    "Ant": _ant,
    "Humanoid": _humanoid,
    "HumanoidStandup": _humanoid,
    "Reacher": _reacher,
    "Pusher": _pusher,
    "InvertedDoublePendulum": _inverted_double_pendulum,
}


class GymTask(Task):
    """A registered Gymnasium env; MuJoCo envs also expose model, data and the physics state."""

    def __init__(self, env_id: str, *, seed: int | None, render: bool) -> None:
        import gymnasium as gym

        if render:
            use_headless_gl()
        self._env = gym.make(env_id, render_mode="rgb_array" if render else None)
        if not isinstance(self._env.action_space, gym.spaces.Box):
            raise ValueError(f"gym/{env_id}: only Box action spaces are supported")
        if not isinstance(self._env.observation_space, gym.spaces.Box):
            raise ValueError(f"gym/{env_id}: only Box observation spaces are supported")
        inner = self._env.unwrapped
        self._mujoco = hasattr(inner, "model") and hasattr(inner, "data")
        observation_dim = int(np.prod(self._env.observation_space.shape))
        action_dim = int(np.prod(self._env.action_space.shape))
        layout = OBSERVATION_LAYOUTS.get(self._env.spec.name) if self._mujoco else None
        super().__init__(
            task_id=f"{SUITE}/{env_id}",
            suite=SUITE,
            observation_names=(
                layout(inner)
                if layout is not None
                else component_names("observation", observation_dim)
            ),
            action_names=(
                actuator_names(inner.model)
                if self._mujoco
                else component_names("action", action_dim)
            ),
            action_low=self._env.action_space.low.reshape(-1),
            action_high=self._env.action_space.high.reshape(-1),
            has_success=False,
            reward_type="dense",
            max_episode_steps=self._env.spec.max_episode_steps,
            seed=seed,
            render=render,
        )
        if len(self.observation_names) != observation_dim:
            raise AssertionError(f"{self.task_id}: observation layout does not match the env")

    @property
    def model(self) -> Any:
        return self._env.unwrapped.model if self._mujoco else None

    @property
    def data(self) -> Any:
        return self._env.unwrapped.data if self._mujoco else None

    def _reset_suite(self, seed: int | None) -> tuple[np.ndarray, dict[str, Any]]:
        observation, info = self._env.reset(seed=seed)
        return observation, dict(info)

    def _step_suite(
        self, action: np.ndarray
    ) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        action = action.astype(self._env.action_space.dtype).reshape(self._env.action_space.shape)
        observation, reward, terminated, truncated, suite_info = self._env.step(action)
        # The v5 MuJoCo envs report their reward terms as info["reward_<term>"].
        components = {
            key.removeprefix("reward_"): float(value)
            for key, value in suite_info.items()
            if key.startswith("reward_")
        }
        info = {**suite_info, REWARD_COMPONENTS_KEY: components}
        return observation, float(reward), terminated, truncated, info

    def _render_suite(self) -> np.ndarray:
        return self._env.render()

    @property
    def reward_terms(self) -> RewardTerms | None:
        return reward_terms(self.task_id.removeprefix(f"{SUITE}/"))

    def get_physics_state(self) -> PhysicsState:
        self._require_mujoco()
        return super().get_physics_state()

    def _restore_extras(self, state: PhysicsState) -> np.ndarray:
        self._require_mujoco()
        return self._env.unwrapped._get_obs()

    def _require_mujoco(self) -> None:
        if not self._mujoco:
            raise NotImplementedError(f"{self.task_id} does not run on MuJoCo: no physics state")

    def close(self) -> None:
        self._env.close()


def reward_terms(env_id: str) -> RewardTerms | None:
    """The terms a v5 MuJoCo env reports as info["reward_<term>"] and sums to its reward
    (`V5_REWARD_TERMS`), without building it; None for the others."""
    if env_id not in V5_REWARD_TERMS:
        return None
    terms, file = V5_REWARD_TERMS[env_id]
    constant = V5_REWARD_CONSTANT.get(env_id)
    return RewardTerms(
        components={name: name for name in terms},
        combination=" + ".join(terms) + (f" + {constant:g}" if constant else ""),
        additive=True,
        source=f"gymnasium 1.4 envs/mujoco/{file}, step",
    )


def make(name: str, *, seed: int | None, render: bool) -> GymTask:
    import gymnasium as gym

    if name not in gym.registry:
        raise KeyError(name)
    return GymTask(name, seed=seed, render=render)
