"""Meta-World v3: the 50 goal-observable Sawyer tasks, dense (the suite's v2 reward) or sparse."""

from __future__ import annotations

from typing import Any

import numpy as np

from cac_explain.envs.base import (
    REWARD_COMPONENTS_KEY,
    SUCCESS_KEY,
    TASK_VARIATIONS,
    PhysicsState,
    RewardTerms,
    Task,
    use_headless_gl,
)

SUITE = "metaworld"
SPARSE_SUFFIX = "-sparse"
MAX_EPISODE_STEPS = 500
RENDER_CAMERA = "corner"

# metaworld.env_dict.ALL_V3_ENVIRONMENTS, spelled out so that listing tasks never imports the suite.
TASK_NAMES: tuple[str, ...] = (
    "assembly-v3", "basketball-v3", "bin-picking-v3", "box-close-v3",
    "button-press-topdown-v3", "button-press-topdown-wall-v3", "button-press-v3",
    "button-press-wall-v3", "coffee-button-v3", "coffee-pull-v3", "coffee-push-v3",
    "dial-turn-v3", "disassemble-v3", "door-close-v3", "door-lock-v3", "door-open-v3",
    "door-unlock-v3", "hand-insert-v3", "drawer-close-v3", "drawer-open-v3", "faucet-open-v3",
    "faucet-close-v3", "hammer-v3", "handle-press-side-v3", "handle-press-v3",
    "handle-pull-side-v3", "handle-pull-v3", "lever-pull-v3", "pick-place-wall-v3",
    "pick-out-of-hole-v3", "pick-place-v3", "plate-slide-v3", "plate-slide-side-v3",
    "plate-slide-back-v3", "plate-slide-back-side-v3", "peg-insert-side-v3",
    "peg-unplug-side-v3", "soccer-v3", "stick-push-v3", "stick-pull-v3", "push-v3",
    "push-wall-v3", "push-back-v3", "reach-v3", "reach-wall-v3", "shelf-place-v3",
    "sweep-into-v3", "sweep-v3", "window-open-v3", "window-close-v3",
)  # fmt: skip

ACTION_NAMES: tuple[str, ...] = (
    "end-effector dx",
    "end-effector dy",
    "end-effector dz",
    "gripper effort",
)

REWARD_COMPONENT_NAMES: tuple[str, ...] = (
    "near_object",
    "grasp_success",
    "grasp_reward",
    "in_place_reward",
    "obj_to_target",
    "unscaled_reward",
)


# The tasks whose reward terms are declared, each read from its v2 reward function
# (`compute_reward`, reward_function_version "v2", the suite's default) in metaworld 3.1.1. Hammer
# returns (reward, reward_grab, reward_quat, reward_in_place, success) and `evaluate_state` files
# reward_quat under "near_object".
REWARD_TERMS: dict[str, RewardTerms] = {
    "hammer-v3": RewardTerms(
        components={
            "grasp_reward": "grasp_reward",
            "in_place_reward": "in_place_reward",
            "reward_quat": "near_object",
        },
        combination="(2 grasp_reward + 6 in_place_reward) x reward_quat, replaced by 10 on "
        "success when it exceeds 5",
        additive=False,
        source="metaworld 3.1.1 envs/sawyer_hammer_v3.py, compute_reward",
    ),
}


def _frame_names(prefix: str) -> list[str]:
    names = [f"{prefix}hand {axis}" for axis in "xyz"] + [f"{prefix}gripper opening"]
    for obj in ("object 1", "object 2"):
        names += [f"{prefix}{obj} {axis}" for axis in "xyz"]
        names += [f"{prefix}{obj} {axis}" for axis in ("qw", "qx", "qy", "qz")]
    return names


# SawyerXYZEnv._get_obs: current frame (18), previous frame (18), goal position (3). Tasks with
# one object leave object 2 as zeros.
OBSERVATION_NAMES: tuple[str, ...] = tuple(
    _frame_names("") + _frame_names("previous ") + [f"goal {axis}" for axis in "xyz"]
)
FRAME_SIZE = 18


def task_ids() -> list[str]:
    return [f"{SUITE}/{name}" for name in TASK_NAMES] + [
        f"{SUITE}/{name}{SPARSE_SUFFIX}" for name in TASK_NAMES
    ]


class MetaWorldTask(Task):
    """One Meta-World v3 task under a task variation (`TASK_VARIATIONS`).

    `fixed`: the object and goal configuration is drawn once from `seed` at construction and kept
    for every episode. This is what the suite's goal-observable classes do
    (`metaworld/env_dict.py`, `_create_observable_goal_envs`: reset once under
    `np.random.seed(seed)`, then `_freeze_rand_vec = True`) and what the ACE code trains on
    (ACE `envs/metaworld_env.py` builds that class with `seed=seed` and never unfreezes it).
    `per-episode`: a new configuration at every reset, drawn from the env's own seeded
    `np_random` (metaworld's `seeded_rand_vec`) so that a seeded reset reproduces it; what this
    project's runs trained on before the variation was recorded.
    """

    def __init__(
        self, name: str, *, sparse: bool, seed: int | None, render: bool, variation: str
    ) -> None:
        from metaworld.env_dict import ALL_V3_ENVIRONMENTS_GOAL_OBSERVABLE

        if variation not in TASK_VARIATIONS:
            raise ValueError(f"task_variation must be one of {TASK_VARIATIONS}, got {variation!r}")
        if render:
            use_headless_gl()
        env_cls = ALL_V3_ENVIRONMENTS_GOAL_OBSERVABLE[f"{name}-goal-observable"]
        self._env = env_cls(seed=seed, render_mode="rgb_array" if render else None)
        self.variation = variation
        if variation == "per-episode":
            self._env._freeze_rand_vec = False
            self._env.seeded_rand_vec = True
        if render:
            self._env.mujoco_renderer.camera_id = self._env.model.camera(RENDER_CAMERA).id
        self._sparse = sparse
        self._last_observation: np.ndarray | None = None
        super().__init__(
            task_id=f"{SUITE}/{name}{SPARSE_SUFFIX if sparse else ''}",
            suite=SUITE,
            observation_names=OBSERVATION_NAMES,
            action_names=ACTION_NAMES,
            action_low=-np.ones(len(ACTION_NAMES)),
            action_high=np.ones(len(ACTION_NAMES)),
            has_success=True,
            reward_type="sparse" if sparse else "dense",
            max_episode_steps=MAX_EPISODE_STEPS,
            seed=seed,
            render=render,
        )

    @property
    def model(self) -> Any:
        return self._env.model

    @property
    def data(self) -> Any:
        return self._env.data

    def _reset_suite(self, seed: int | None) -> tuple[np.ndarray, dict[str, Any]]:
        if seed is not None:
            self._env.seed(seed)
        observation, info = self._env.reset()
        self._last_observation = observation.copy()
        return observation, dict(info)

    def _step_suite(
        self, action: np.ndarray
    ) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        observation, dense_reward, terminated, truncated, suite_info = self._env.step(action)
        self._last_observation = observation.copy()
        success = bool(suite_info["success"])
        components = {key: float(suite_info[key]) for key in REWARD_COMPONENT_NAMES}
        components["dense_reward"] = float(dense_reward)
        reward = float(success) if self._sparse else float(dense_reward)
        info = {SUCCESS_KEY: success, REWARD_COMPONENTS_KEY: components}
        return observation, reward, terminated, truncated, info

    def _render_suite(self) -> np.ndarray:
        return self._env.render()

    @property
    def reward_terms(self) -> RewardTerms | None:
        return reward_terms(self.task_id.removeprefix(f"{SUITE}/"))

    def _state_extras(self) -> dict[str, np.ndarray | None]:
        if self._last_observation is None:
            raise RuntimeError("reset() the task before reading its physics state")
        return {
            "goal": np.asarray(self._env._target_pos, dtype=np.float64).copy(),
            "previous_frame": self._last_observation[FRAME_SIZE : 2 * FRAME_SIZE].copy(),
        }

    def _restore_extras(self, state: PhysicsState) -> np.ndarray:
        env = self._env
        env._target_pos = np.asarray(state.goal, dtype=np.float64).copy()
        for site_name, position in env._target_site_config:
            env._set_pos_site(site_name, position)
        env._prev_obs = np.asarray(state.previous_frame, dtype=np.float64).copy()
        # As in SawyerXYZEnv.step: frame-stack, then clip to the observation bounds.
        observation = np.clip(
            env._get_obs(),
            env.sawyer_observation_space.low,
            env.sawyer_observation_space.high,
        )
        self._last_observation = observation.copy()
        return observation

    def close(self) -> None:
        self._env.close()


def reward_terms(name: str) -> RewardTerms | None:
    """The declared terms of a task's dense reward (`REWARD_TERMS`), without building it; a
    sparse task's reward is its success alone."""
    return None if name.endswith(SPARSE_SUFFIX) else REWARD_TERMS.get(name)


def make(
    name: str, *, seed: int | None, render: bool, task_variation: str = "fixed"
) -> MetaWorldTask:
    """`name` is a task id without the suite prefix, e.g. `hammer-v3` or `hammer-v3-sparse`."""
    sparse = name.endswith(SPARSE_SUFFIX)
    base_name = name.removesuffix(SPARSE_SUFFIX)
    if base_name not in TASK_NAMES:
        raise KeyError(base_name)
    return MetaWorldTask(
        base_name, sparse=sparse, seed=seed, render=render, variation=task_variation
    )
