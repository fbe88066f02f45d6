"""DeepMind Control: `dmc/<domain>-<task>`, dict observations flattened in the task's own order."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from cac_explain.envs.base import (
    PhysicsState,
    Task,
    actuator_names,
    body_names,
    component_names,
    joint_position_names,
    joint_velocity_names,
    sensor_names,
    use_headless_gl,
)

SUITE = "dmc"
RENDER_SIZE = (480, 480)

# dm_control.suite.ALL_TASKS, spelled out so that listing tasks never imports the suite.
TASKS: tuple[tuple[str, str], ...] = (
    ("acrobot", "swingup"), ("acrobot", "swingup_sparse"), ("ball_in_cup", "catch"),
    ("cartpole", "balance"), ("cartpole", "balance_sparse"), ("cartpole", "swingup"),
    ("cartpole", "swingup_sparse"), ("cartpole", "two_poles"), ("cartpole", "three_poles"),
    ("cheetah", "run"), ("dog", "stand"), ("dog", "walk"), ("dog", "trot"), ("dog", "run"),
    ("dog", "fetch"), ("finger", "spin"), ("finger", "turn_easy"), ("finger", "turn_hard"),
    ("fish", "upright"), ("fish", "swim"), ("hopper", "stand"), ("hopper", "hop"),
    ("humanoid", "stand"), ("humanoid", "walk"), ("humanoid", "run"),
    ("humanoid", "run_pure_state"), ("humanoid_CMU", "stand"), ("humanoid_CMU", "walk"),
    ("humanoid_CMU", "run"), ("lqr", "lqr_2_1"), ("lqr", "lqr_6_2"),
    ("manipulator", "bring_ball"), ("manipulator", "bring_peg"), ("manipulator", "insert_ball"),
    ("manipulator", "insert_peg"), ("pendulum", "swingup"), ("point_mass", "easy"),
    ("point_mass", "hard"), ("quadruped", "walk"), ("quadruped", "run"),
    ("quadruped", "escape"), ("quadruped", "fetch"), ("reacher", "easy"), ("reacher", "hard"),
    ("stacker", "stack_2"), ("stacker", "stack_4"), ("swimmer", "swimmer6"),
    ("swimmer", "swimmer15"), ("walker", "stand"), ("walker", "walk"), ("walker", "run"),
)  # fmt: skip

# Tasks whose reward is 0/1 (the rest are dense, shaped with dm_control's `tolerance`).
SPARSE_TASKS = frozenset(
    {("acrobot", "swingup_sparse"), ("cartpole", "balance_sparse"), ("cartpole", "swingup_sparse"),
     ("ball_in_cup", "catch")}
)  # fmt: skip


def task_ids() -> list[str]:
    return [f"{SUITE}/{domain}-{task}" for domain, task in TASKS]


def split_name(name: str) -> tuple[str, str]:
    """`cheetah-run` -> (`cheetah`, `run`); domains never contain a dash."""
    domain, _, task = name.partition("-")
    if (domain, task) not in TASKS:
        raise KeyError(name)
    return domain, task


# --- names of observation entries --------------------------------------------------------------

NameRule = Callable[[Any, int], "list[str] | None"]


def _qpos_tail(skip: int) -> NameRule:
    def rule(model: Any, size: int) -> list[str] | None:
        names = joint_position_names(model)[skip:]
        return names if len(names) == size else None

    return rule


def _qvel(model: Any, size: int) -> list[str] | None:
    names = joint_velocity_names(model)
    return names if len(names) == size else None


def _sensors_of_type(*sensor_types: str) -> NameRule:
    def rule(model: Any, size: int) -> list[str] | None:
        import mujoco

        wanted = {int(getattr(mujoco.mjtSensor, name)) for name in sensor_types}
        ids = [i for i in range(model.nsensor) if int(model.sensor_type[i]) in wanted]
        names = sensor_names(model, ids)
        return names if len(names) == size else None

    return rule


def _fixed(*names: str) -> NameRule:
    def rule(model: Any, size: int) -> list[str] | None:
        return list(names) if len(names) == size else None

    return rule


def _body_matrix_entries(entries: tuple[str, ...], first_body: int) -> NameRule:
    """Entries of body rotation matrices, body-major (as `xmat[first_body:, entries].ravel()`)."""

    def rule(model: Any, size: int) -> list[str] | None:
        names = [
            f"{body} orientation {entry}"
            for body in body_names(model)[first_body:]
            for entry in entries
        ]
        return names if len(names) == size else None

    return rule


def _cartpole_position(model: Any, size: int) -> list[str] | None:
    # Cartpole.bounded_position: the slider, then (zz, xz) of each pole's rotation matrix.
    poles = _body_matrix_entries(("zz", "xz"), 2)(model, size - 1)
    return None if poles is None else ["slider", *poles]


def _hinges(model: Any) -> list[int]:
    import mujoco

    return [j for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE]


def _quadruped_egocentric_state(model: Any, size: int) -> list[str] | None:
    hinges = _hinges(model)
    names = (
        joint_position_names(model, hinges)
        + joint_velocity_names(model, hinges)
        + [f"{name} activation" for name in actuator_names(model)]
    )
    return names if len(names) == size else None


def _named_bodies_in_frame(label: str, bodies: tuple[str, ...]) -> NameRule:
    def rule(model: Any, size: int) -> list[str] | None:
        names = [f"{body} {axis} ({label})" for body in bodies for axis in "xyz"]
        return names if len(names) == size else None

    return rule


_ARM_JOINTS = ("arm_root", "arm_shoulder", "arm_elbow", "arm_wrist",
               "finger", "fingertip", "thumb", "thumbtip")  # fmt: skip
_ARM_RULES: dict[str, NameRule] = {
    "arm_pos": _fixed(*(f"{joint} {f}" for joint in _ARM_JOINTS for f in ("sin", "cos"))),
    "arm_vel": _fixed(*(f"{joint} velocity" for joint in _ARM_JOINTS)),
    "hand_pos": _fixed("hand x", "hand z", "hand qw", "hand qy"),
}

# Rules by observation key, tried before the domain-independent fallback; each was written from
# the domain's `get_observation` in dm_control/suite/<domain>.py.
DOMAIN_RULES: dict[str, dict[str, NameRule]] = {
    "acrobot": {
        "orientations": _fixed(
            "upper_arm orientation xz", "lower_arm orientation xz",
            "upper_arm orientation zz", "lower_arm orientation zz",
        ),
    },
    "cartpole": {"position": _cartpole_position},
    "cheetah": {"position": _qpos_tail(1)},
    "hopper": {"position": _qpos_tail(1), "touch": _fixed("touch_toe", "touch_heel")},
    "finger": {
        "position": _fixed("proximal", "distal", "tip x (to spinner)", "tip z (to spinner)"),
        "velocity": _fixed("proximal velocity", "distal velocity", "hinge velocity"),
        "touch": _fixed("touchtop", "touchbottom"),
        "target_position": _fixed("target x (to spinner)", "target z (to spinner)"),
        "dist_to_target": _fixed("tip distance to target"),
    },
    "fish": {
        "upright": _fixed("torso upright"),
        "joint_angles": _fixed("tail1", "tail_twist", "tail2", "finright_roll", "finright_pitch",
                               "finleft_roll", "finleft_pitch"),
        "target": _fixed("target x (mouth frame)", "target y (mouth frame)",
                         "target z (mouth frame)"),
    },
    "humanoid": {
        "joint_angles": _qpos_tail(7),
        "head_height": _fixed("head height"),
        "extremities": _named_bodies_in_frame(
            "torso frame", ("left_hand", "left_foot", "right_hand", "right_foot")
        ),
        "torso_vertical": _fixed("torso orientation zx", "torso orientation zy",
                                 "torso orientation zz"),
        "com_velocity": _fixed("center of mass vx", "center of mass vy", "center of mass vz"),
    },
    "humanoid_CMU": {
        "joint_angles": _qpos_tail(7),
        "head_height": _fixed("head height"),
        "extremities": _named_bodies_in_frame("thorax frame", ("lhand", "lfoot", "rhand", "rfoot")),
        "torso_vertical": _fixed("torso orientation zx", "torso orientation zy",
                                 "torso orientation zz"),
        "com_velocity": _fixed("center of mass vx", "center of mass vy", "center of mass vz"),
    },
    "manipulator": _ARM_RULES,
    "stacker": _ARM_RULES,
    "pendulum": {"orientation": _fixed("pole orientation zz", "pole orientation xz")},
    "quadruped": {
        "egocentric_state": _quadruped_egocentric_state,
        "torso_velocity": _fixed("torso vx", "torso vy", "torso vz"),
        "torso_upright": _fixed("torso upright"),
        "imu": _sensors_of_type("mjSENS_GYRO", "mjSENS_ACCELEROMETER"),
        "force_torque": _sensors_of_type("mjSENS_FORCE", "mjSENS_TORQUE"),
        "origin": _fixed("origin x (torso frame)", "origin y (torso frame)",
                         "origin z (torso frame)"),
        "target_position": _fixed("target x (torso frame)", "target y (torso frame)",
                                  "target z (torso frame)"),
    },
    "reacher": {"to_target": _fixed("finger to target x", "finger to target y")},
    "swimmer": {
        "joints": _qpos_tail(3),
        "to_target": _fixed("nose to target x (head frame)", "nose to target y (head frame)"),
    },
    "walker": {
        "orientations": _body_matrix_entries(("xx", "xz"), 1),
        "height": _fixed("torso height"),
    },
}  # fmt: skip

# Keys whose meaning is the same in every domain that uses them.
COMMON_RULES: dict[str, NameRule] = {
    "position": _qpos_tail(0),
    "velocity": _qvel,
    "touch": _sensors_of_type("mjSENS_TOUCH"),
}


def observation_names(domain: str, observation_sizes: dict[str, int], model: Any) -> list[str]:
    """Names in the flattening order: the task's observation keys in order, each entry in order.

    Entries no rule explains are named `<key>[i]` (or `<key>` for scalars).
    """
    names: list[str] = []
    for key, size in observation_sizes.items():
        rule = DOMAIN_RULES.get(domain, {}).get(key) or COMMON_RULES.get(key)
        resolved = rule(model, size) if rule is not None else None
        names += resolved if resolved is not None else component_names(key, size)
    return names


# --- the task ----------------------------------------------------------------------------------


class DMCTask(Task):
    """One dm_control suite task; actions are rescaled from [-1, 1] to the action spec's bounds."""

    def __init__(self, domain: str, task: str, *, seed: int | None, render: bool) -> None:
        use_headless_gl()
        from dm_control import suite

        self._env = suite.load(domain, task, task_kwargs={"random": seed})
        self._domain = domain
        spec = self._env.action_spec()
        sizes = {
            key: int(np.prod(value.shape)) for key, value in self._env.observation_spec().items()
        }
        super().__init__(
            task_id=f"{SUITE}/{domain}-{task}",
            suite=SUITE,
            observation_names=observation_names(domain, sizes, self.model),
            action_names=actuator_names(self.model),
            action_low=np.broadcast_to(spec.minimum, spec.shape),
            action_high=np.broadcast_to(spec.maximum, spec.shape),
            has_success=False,
            reward_type="sparse" if (domain, task) in SPARSE_TASKS else "dense",
            # lqr runs without a time limit.
            max_episode_steps=(
                round(self._env._step_limit) if np.isfinite(self._env._step_limit) else None
            ),
            seed=seed,
            render=render,
        )

    @property
    def model(self) -> Any:
        return self._env.physics.model.ptr

    @property
    def data(self) -> Any:
        return self._env.physics.data.ptr

    @property
    def physics(self) -> Any:
        """The dm_control `Physics`, for its named indexing."""
        return self._env.physics

    def _reset_suite(self, seed: int | None) -> tuple[np.ndarray, dict[str, Any]]:
        if seed is not None:
            # dm_control draws every episode's initial state from the task's RandomState; it has
            # no public re-seeding call, so the state is replaced.
            self._env.task._random = np.random.RandomState(seed)
        time_step = self._env.reset()
        return self._flatten(time_step.observation), {}

    def _step_suite(
        self, action: np.ndarray
    ) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        time_step = self._env.step(action)
        # A dm_control episode ends at its time limit (discount 1) or, in a few tasks, on a
        # terminal state (discount 0).
        terminated = time_step.last() and time_step.discount == 0.0
        truncated = time_step.last() and not terminated
        reward = 0.0 if time_step.reward is None else float(time_step.reward)
        return self._flatten(time_step.observation), reward, terminated, truncated, {}

    def _render_suite(self) -> np.ndarray:
        height, width = RENDER_SIZE
        return self._env.physics.render(height=height, width=width, camera_id=0)

    def _restore_extras(self, state: PhysicsState) -> np.ndarray:
        return self._flatten(self._env.task.get_observation(self._env.physics))

    def _flatten(self, observation: dict[str, Any]) -> np.ndarray:
        return np.concatenate(
            [np.asarray(value, np.float64).reshape(-1) for value in observation.values()]
        )

    def close(self) -> None:
        self._env.close()


def make(name: str, *, seed: int | None, render: bool) -> DMCTask:
    domain, task = split_name(name)
    return DMCTask(domain, task, seed=seed, render=render)
