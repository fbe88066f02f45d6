"""panda-gym 3 (PyBullet): the Franka Panda reach, push, slide, pick-and-place, stack, flip tasks.

Goal-conditioned dict observations are flattened as observation, achieved_goal, desired_goal.
The task runs on PyBullet, not MuJoCo: `model` / `data` are None and `simulator` is "pybullet".
A frame's physics state is the base pose and velocity of every body and the position and velocity
of every movable joint (PyBullet's own `saveState` lives only in the client's memory, so it cannot
go into a recorded rollout); frames are drawn with PyBullet's TinyRenderer, which needs no GL.
"""

from __future__ import annotations

import ctypes
import functools
import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np

from cac_explain.envs.base import (
    REWARD_COMPONENTS_KEY,
    SUCCESS_KEY,
    PhysicsState,
    RewardType,
    Simulator,
    Task,
)

SUITE = "panda"

TASKS = ("Reach", "Push", "Slide", "PickAndPlace", "Stack", "Flip")
# panda_gym/__init__.py registers Panda{task}{Joints}{Dense}-v3 for every task.
LISTED_IDS: tuple[str, ...] = tuple(
    f"Panda{task}{control}{reward}-v3"
    for control in ("", "Joints")
    for reward in ("", "Dense")
    for task in TASKS
)

# Dict observations are flattened in this order (GoalEnv convention).
GOAL_KEYS = ("observation", "achieved_goal", "desired_goal")

EE_ACTION_NAMES = ("end-effector dx", "end-effector dy", "end-effector dz")
GRIPPER_ACTION_NAME = "fingers width change"
ARM_JOINTS = 7

# RobotTaskEnv.render's camera: the panda-gym defaults, so frames look like the suite's own.
CAMERA_TARGET = (0.0, 0.0, 0.0)
CAMERA_DISTANCE = 1.4
CAMERA_YAW = 45.0
CAMERA_PITCH = -30.0
CAMERA_FOV = 60.0

# Flip's cube when its texture is missing (see _tolerate_missing_textures): opaque orange.
UNTEXTURED_RGBA = (0.95, 0.55, 0.1, 1.0)


def task_ids() -> list[str]:
    return [f"{SUITE}/{env_id}" for env_id in LISTED_IDS]


def _axes(label: str, axes: str | tuple[str, ...]) -> list[str]:
    return [f"{label} {axis}" for axis in axes]


QUATERNION_AXES = ("qx", "qy", "qz", "qw")  # PyBullet's order


def _object_names(label: str, quaternion: bool) -> list[str]:
    # Push/Slide/PickAndPlace/Stack.get_obs: position, Euler rotation (getEulerFromQuaternion:
    # roll, pitch, yaw), linear and angular velocity; Flip.get_obs has the quaternion instead.
    rotation = QUATERNION_AXES if quaternion else ("roll", "pitch", "yaw")
    return (
        _axes(label, "xyz")
        + _axes(label, rotation)
        + _axes(label, ("vx", "vy", "vz"))
        + _axes(label, ("wx", "wy", "wz"))
    )


def _observation_names(family: str, block_gripper: bool) -> list[str]:
    # Panda.get_obs: end-effector position and velocity, the fingers' width unless blocked.
    names = _axes("end-effector", "xyz") + _axes("end-effector", ("vx", "vy", "vz"))
    if not block_gripper:
        names.append("fingers width")
    if family == "Reach":
        # Reach.get_obs is empty; its achieved goal is the end-effector position.
        goal_parts = [""]
    elif family == "Stack":
        names += _object_names("object 1", quaternion=False)
        names += _object_names("object 2", quaternion=False)
        goal_parts = [" object 1", " object 2"]
    else:
        names += _object_names("object", quaternion=family == "Flip")
        goal_parts = [""]
    goal_axes: str | tuple[str, ...] = QUATERNION_AXES if family == "Flip" else "xyz"
    for kind in ("achieved goal", "desired goal"):
        for part in goal_parts:
            names += _axes(f"{kind}{part}", goal_axes)
    return names


@contextmanager
def _stdout_to_stderr() -> Iterator[None]:
    """Send what PyBullet's C code prints on connect (its `argv[i]=` lines) to stderr.

    The lines are written with C stdio, so the C buffer is flushed before stdout comes back;
    otherwise they would land in the middle of a command's JSON output. The redirect is of the
    process's file descriptor 1, so for the moment of the connect other threads' stdout goes to
    stderr too.
    """
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        os.dup2(2, 1)
        yield
    finally:
        ctypes.CDLL(None).fflush(None)
        os.dup2(saved, 1)
        os.close(saved)


def _tolerate_missing_textures() -> None:
    """Build boxes whose texture file is missing without it, instead of failing.

    The panda-gym 3.0.7 wheel lacks `assets/colored_cube.png`, which Flip's object and target
    load (qgallouedec/panda-gym#71: every PandaFlip id raises "Error loading texture"). A texture
    is only drawn, never simulated, so the cube is built untextured (the object in an opaque
    colour; its rgba was left to the texture); observations and dynamics are the suite's. Where
    the file exists the wrapper changes nothing.
    """
    from panda_gym import assets
    from panda_gym.pybullet import PyBullet

    original = PyBullet.create_box
    if getattr(original, "tolerates_missing_textures", False):
        return

    @functools.wraps(original)
    def create_box(self: Any, *args: Any, texture: str | None = None, **kwargs: Any) -> None:
        if texture is not None and not os.path.isfile(
            os.path.join(assets.get_data_path(), texture)
        ):
            texture = None
            if kwargs.get("rgba_color") is None:
                kwargs["rgba_color"] = np.array(UNTEXTURED_RGBA)
        original(self, *args, texture=texture, **kwargs)

    create_box.tolerates_missing_textures = True  # type: ignore[attr-defined]
    PyBullet.create_box = create_box  # type: ignore[method-assign]


class PandaTask(Task):
    """One panda-gym task; episodes end on success (`terminated`), as the suite defines them.

    Seeding: panda-gym gives every reset without a seed a fresh, unseeded generator, so each
    reset here passes a seed: the one asked for, or one drawn from this task's own generator
    (seeded by the first reset), so that every later episode is reproducible too. Flip draws its
    goal rotation from SciPy's global generator; it is drawn from the task's generator instead.
    """

    def __init__(self, env_id: str, *, seed: int | None, render: bool) -> None:
        import gymnasium as gym

        from cac_explain.extras import require

        require("panda", "the panda-gym tasks")
        with _stdout_to_stderr():
            import panda_gym  # noqa: F401  (registers the Panda*-v3 ids)
            import pybullet

            _tolerate_missing_textures()
            self._env = gym.make(env_id)
        self._env_id = env_id
        inner = self._env.unwrapped
        self._family = next(task for task in TASKS if env_id.startswith(f"Panda{task}"))
        self._pybullet = pybullet
        self._sim = inner.sim
        self._client = inner.sim.physics_client
        robot = inner.robot
        if self._family == "Flip":
            self._seed_flip_goal(inner.task)
        if robot.control_type == "ee":
            action_names = list(EE_ACTION_NAMES)
        else:
            robot_id = inner.sim._bodies_idx[robot.body_name]
            action_names = [
                f"{self._client.getJointInfo(robot_id, joint)[1].decode()} change"
                for joint in range(ARM_JOINTS)
            ]
        if not robot.block_gripper:
            action_names.append(GRIPPER_ACTION_NAME)
        # Every body and its movable joints, in body-id order: the layout of qpos and qvel.
        self._bodies = [self._client.getBodyUniqueId(i) for i in range(self._client.getNumBodies())]
        self._joints = {
            body: [
                joint
                for joint in range(self._client.getNumJoints(body))
                if self._client.getJointInfo(body, joint)[2] != pybullet.JOINT_FIXED
            ]
            for body in self._bodies
        }
        reward_type: RewardType = "dense" if "Dense" in env_id else "sparse"
        super().__init__(
            task_id=f"{SUITE}/{env_id}",
            suite=SUITE,
            observation_names=_observation_names(self._family, robot.block_gripper),
            action_names=action_names,
            action_low=self._env.action_space.low,
            action_high=self._env.action_space.high,
            has_success=True,
            reward_type=reward_type,
            max_episode_steps=self._env.spec.max_episode_steps,
            seed=seed,
            render=render,
        )

    @staticmethod
    def _seed_flip_goal(task: Any) -> None:
        from scipy.spatial.transform import Rotation

        # Reads task.np_random at each call: RobotTaskEnv.reset replaces it on every reset.
        task._sample_goal = lambda: Rotation.random(random_state=task.np_random).as_quat()

    @property
    def simulator(self) -> Simulator:
        return "pybullet"

    @property
    def model(self) -> Any:
        return None

    @property
    def data(self) -> Any:
        return None

    def _reset_suite(self, seed: int | None) -> tuple[np.ndarray, dict[str, Any]]:
        if seed is None:
            seed = int(self.np_random.integers(2**31))
        observation, info = self._env.reset(seed=seed)
        return self._flatten(observation), dict(info)

    def _step_suite(
        self, action: np.ndarray
    ) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        action = action.astype(self._env.action_space.dtype)
        observation, reward, terminated, truncated, suite_info = self._env.step(action)
        info = dict(suite_info)
        info[SUCCESS_KEY] = suite_info["is_success"]
        info[REWARD_COMPONENTS_KEY] = {"goal_distance": self._goal_distance(observation)}
        return self._flatten(observation), float(reward), terminated, truncated, info

    def _goal_distance(self, observation: dict[str, np.ndarray]) -> float:
        """What the suite's reward is computed from (Flip: its 1 - <q, q_goal>^2 angle distance)."""
        from panda_gym.utils import angle_distance, distance

        measure = angle_distance if self._family == "Flip" else distance
        return float(measure(observation["achieved_goal"], observation["desired_goal"]))

    def _render_suite(self) -> np.ndarray:
        inner = self._env.unwrapped
        return self.render_frame(inner.render_width, inner.render_height)

    def render_frame(self, width: int, height: int) -> np.ndarray:
        """The current state from panda-gym's camera, (height, width, 3) uint8, via PyBullet's
        TinyRenderer (CPU, no display or GL needed; works whether or not `render=True`)."""
        if width <= 0 or height <= 0:
            raise ValueError(f"frame size must be positive, got {width}x{height}")
        client = self._client
        view = client.computeViewMatrixFromYawPitchRoll(
            cameraTargetPosition=CAMERA_TARGET,
            distance=CAMERA_DISTANCE,
            yaw=CAMERA_YAW,
            pitch=CAMERA_PITCH,
            roll=0.0,
            upAxisIndex=2,
        )
        projection = client.computeProjectionMatrixFOV(
            fov=CAMERA_FOV, aspect=width / height, nearVal=0.1, farVal=100.0
        )
        _, _, rgba, _, _ = client.getCameraImage(
            width=width,
            height=height,
            viewMatrix=view,
            projectionMatrix=projection,
            shadow=True,
            renderer=self._pybullet.ER_TINY_RENDERER,
        )
        return np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[..., :3].copy()

    # --- replay: PyBullet body and joint states -----------------------------------------------

    def get_physics_state(self) -> PhysicsState:
        """qpos: per body its base position and quaternion (x, y, z, qx, qy, qz, qw), then its
        movable joints' positions; qvel: base linear and angular velocity, then joint velocities.
        `goal` is the task's goal; `time` is the simulated time of the episode (PyBullet has no
        clock to restore); act, ctrl and the mocap arrays are empty."""
        client = self._client
        qpos: list[float] = []
        qvel: list[float] = []
        for body in self._bodies:
            position, orientation = client.getBasePositionAndOrientation(body)
            linear, angular = client.getBaseVelocity(body)
            qpos += [*position, *orientation]
            qvel += [*linear, *angular]
            for joint in self._joints[body]:
                angle, velocity, *_ = client.getJointState(body, joint)
                qpos.append(angle)
                qvel.append(velocity)
        return PhysicsState(
            time=self._elapsed_steps * float(self._sim.dt),
            qpos=np.asarray(qpos, dtype=np.float64),
            qvel=np.asarray(qvel, dtype=np.float64),
            act=np.zeros(0),
            ctrl=np.zeros(0),
            mocap_pos=np.zeros((0, 3)),
            mocap_quat=np.zeros((0, 4)),
            goal=np.asarray(self._env.unwrapped.task.goal, dtype=np.float64).copy(),
        )

    def set_physics_state(self, state: PhysicsState) -> np.ndarray:
        """Reset every body and joint to a recorded state; returns the observation it gives."""
        client = self._client
        qpos, qvel = np.asarray(state.qpos), np.asarray(state.qvel)
        expected = sum(7 + len(self._joints[body]) for body in self._bodies)
        if qpos.shape != (expected,) or qvel.shape != (expected - len(self._bodies),):
            raise ValueError(
                f"{self.task_id} has {expected} qpos entries; the state has {qpos.shape}"
            )
        p = v = 0
        for body in self._bodies:
            client.resetBasePositionAndOrientation(body, qpos[p : p + 3], qpos[p + 3 : p + 7])
            client.resetBaseVelocity(body, qvel[v : v + 3], qvel[v + 3 : v + 6])
            p, v = p + 7, v + 6
            for joint in self._joints[body]:
                client.resetJointState(body, joint, qpos[p], qvel[v])
                p, v = p + 1, v + 1
        return self._flat(self._restore_extras(state))

    def _restore_extras(self, state: PhysicsState) -> np.ndarray:
        inner = self._env.unwrapped
        inner.task.goal = np.asarray(state.goal, dtype=np.float64).copy()
        return self._flatten(inner._get_obs())

    def _flatten(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        return np.concatenate(
            [np.asarray(observation[key], dtype=np.float64).reshape(-1) for key in GOAL_KEYS]
        )

    def close(self) -> None:
        self._env.close()


def make(name: str, *, seed: int | None, render: bool) -> PandaTask:
    if name not in LISTED_IDS:
        raise KeyError(name)
    return PandaTask(name, seed=seed, render=render)
