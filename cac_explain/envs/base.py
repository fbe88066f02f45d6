"""What every task offers whatever its suite: the `Task` env, its `TaskSpec`, its `PhysicsState`."""

from __future__ import annotations

import abc
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal

import gymnasium as gym
import numpy as np

RewardType = Literal["dense", "sparse"]
Simulator = Literal["mujoco", "pybullet"]

SUCCESS_KEY = "success"
"""`info[SUCCESS_KEY]` is a bool on every step of a task whose suite defines success."""

REWARD_COMPONENTS_KEY = "reward_components"
"""`info[REWARD_COMPONENTS_KEY]` maps each reward term the suite reports to a float (maybe none)."""

TASK_VARIATIONS = ("fixed", "per-episode")
"""How a task's initial configuration (objects, goal) varies between episodes, for suites with a
frozen-configuration mode (Meta-World): `fixed`, one configuration drawn from the seed the task is
made with; `per-episode`, a new one at every seeded reset. Other suites draw theirs every reset."""


@dataclass(frozen=True)
class RewardTerms:
    """Which of a task's reward components are terms of its reward, and how they make it.

    `components` maps each term's name to its key in `info[REWARD_COMPONENTS_KEY]` (a suite may
    report a term under another name: Meta-World's hammer calls its orientation factor
    `near_object`); `additive`: the reward is the terms' weighted sum plus a constant, so a
    weight split by term decomposes the total's; otherwise the terms combine in another way (a
    product) and the split is by term, not a sum. `combination` says the formula in words and
    `source` the suite's file it was read from."""

    components: Mapping[str, str]
    combination: str
    additive: bool
    source: str

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self.components)

    def to_record(self) -> dict[str, Any]:
        """What a run stores of the declaration (run.json's `reward_terms`)."""
        return {
            "names": list(self.names),
            "components": dict(self.components),
            "combination": self.combination,
            "additive": self.additive,
            "source": self.source,
        }

    def values(self, info: Mapping[str, Any]) -> list[float]:
        """The terms of one step, in `names` order, from its `info` (NaN where one is missing)."""
        reported = info.get(REWARD_COMPONENTS_KEY, {})
        return [float(reported.get(key, np.nan)) for key in self.components.values()]


@dataclass(frozen=True)
class TaskSpec:
    """The static description of a task: what `cac-explain tasks` lists without building the env."""

    task_id: str
    suite: str
    observation_dim: int
    action_dim: int
    action_names: tuple[str, ...]
    has_success: bool
    reward_type: RewardType
    max_episode_steps: int | None

    def to_dict(self) -> dict[str, Any]:
        return {
            "id": self.task_id,
            "suite": self.suite,
            "observation_dim": self.observation_dim,
            "action_dim": self.action_dim,
            "action_names": list(self.action_names),
            "has_success": self.has_success,
            "reward_type": self.reward_type,
            "max_episode_steps": self.max_episode_steps,
        }


@dataclass
class PhysicsState:
    """Everything a replay must restore so that the task reproduces a recorded observation.

    `goal` holds a goal that lives outside the simulator (Meta-World's target, Fetch's desired
    goal); `previous_frame` holds Meta-World's frame-stacked previous 18 observation entries.

    Restoring runs `mj_forward`, so every derived quantity is that of the restored state. Meta-World
    and dm_control compute observations the same way, so they come back exactly; Gymnasium's MuJoCo
    and Robotics envs read body positions and contact forces left over from the last substep's
    forward pass, so those entries come back to within one substep (qpos/qvel entries exactly).
    """

    time: float
    qpos: np.ndarray
    qvel: np.ndarray
    act: np.ndarray
    ctrl: np.ndarray
    mocap_pos: np.ndarray
    mocap_quat: np.ndarray
    goal: np.ndarray | None = None
    previous_frame: np.ndarray | None = None

    def to_dict(self) -> dict[str, Any]:
        """Plain lists, ready for JSON."""
        arrays = {
            name: None if value is None else np.asarray(value).tolist()
            for name, value in self._array_fields().items()
        }
        return {"time": self.time, **arrays}

    @classmethod
    def from_dict(cls, record: Mapping[str, Any]) -> PhysicsState:
        def array(name: str) -> np.ndarray | None:
            value = record.get(name)
            return None if value is None else np.asarray(value, dtype=np.float64)

        return cls(
            time=float(record["time"]),
            qpos=array("qpos"),
            qvel=array("qvel"),
            act=array("act"),
            ctrl=array("ctrl"),
            mocap_pos=array("mocap_pos").reshape(-1, 3),
            mocap_quat=array("mocap_quat").reshape(-1, 4),
            goal=array("goal"),
            previous_frame=array("previous_frame"),
        )

    def _array_fields(self) -> dict[str, np.ndarray | None]:
        return {
            "qpos": self.qpos,
            "qvel": self.qvel,
            "act": self.act,
            "ctrl": self.ctrl,
            "mocap_pos": self.mocap_pos,
            "mocap_quat": self.mocap_quat,
            "goal": self.goal,
            "previous_frame": self.previous_frame,
        }

    @classmethod
    def capture(cls, model: Any, data: Any, **extra: np.ndarray | None) -> PhysicsState:
        """Copy the integration state out of a `mujoco.MjData`."""
        return cls(
            time=float(data.time),
            qpos=data.qpos.copy(),
            qvel=data.qvel.copy(),
            act=data.act.copy(),
            ctrl=data.ctrl.copy(),
            mocap_pos=data.mocap_pos.copy().reshape(model.nmocap, 3),
            mocap_quat=data.mocap_quat.copy().reshape(model.nmocap, 4),
            **extra,
        )

    def apply(self, model: Any, data: Any) -> None:
        """Write the integration state into a `mujoco.MjData` and recompute derived quantities."""
        import mujoco

        data.time = self.time
        data.qpos[:] = self.qpos
        data.qvel[:] = self.qvel
        if model.na:
            data.act[:] = self.act
        if model.nu:
            data.ctrl[:] = self.ctrl
        if model.nmocap:
            data.mocap_pos[:] = self.mocap_pos
            data.mocap_quat[:] = self.mocap_quat
        mujoco.mj_forward(model, data)
        # Contact forces (cfrc_ext, used in Ant/Humanoid observations) are only filled by this call.
        mujoco.mj_rnePostConstraint(model, data)


@dataclass
class _Scaling:
    """Affine map from the uniform action box [-1, 1] to the suite's own action bounds."""

    low: np.ndarray
    high: np.ndarray
    identity: bool = field(init=False)

    def __post_init__(self) -> None:
        self.identity = bool(np.all(self.low == -1.0) and np.all(self.high == 1.0))

    def to_suite(self, action: np.ndarray) -> np.ndarray:
        action = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        if self.identity:
            return action
        return self.low + (action + 1.0) * 0.5 * (self.high - self.low)


class Task(gym.Env[np.ndarray, np.ndarray], abc.ABC):
    """A Gymnasium env with float32 flat observations, actions in [-1, 1] and a name per dimension.

    Subclasses adapt one suite; they fill in the abstract hooks and never change this interface.
    `step` returns `info[SUCCESS_KEY]` (where the suite defines success) and
    `info[REWARD_COMPONENTS_KEY]`; the seed given to `make` seeds the first `reset`.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"]}

    def __init__(
        self,
        *,
        task_id: str,
        suite: str,
        observation_names: Sequence[str],
        action_names: Sequence[str],
        action_low: np.ndarray,
        action_high: np.ndarray,
        has_success: bool,
        reward_type: RewardType,
        max_episode_steps: int | None,
        seed: int | None,
        render: bool,
    ) -> None:
        self.task_id = task_id
        self.suite = suite
        self.observation_names: tuple[str, ...] = tuple(observation_names)
        self.action_names: tuple[str, ...] = tuple(action_names)
        self.has_success = has_success
        self.reward_type: RewardType = reward_type
        self.max_episode_steps = max_episode_steps
        self.render_mode = "rgb_array" if render else None
        self._scaling = _Scaling(
            np.asarray(action_low, np.float64), np.asarray(action_high, np.float64)
        )
        self._pending_seed = seed
        self.observation_space = gym.spaces.Box(
            -np.inf, np.inf, shape=(len(self.observation_names),), dtype=np.float32
        )
        self.action_space = gym.spaces.Box(
            -1.0, 1.0, shape=(len(self.action_names),), dtype=np.float32
        )
        if seed is not None:
            self.action_space.seed(seed)
        self._elapsed_steps = 0

    @property
    def task_spec(self) -> TaskSpec:
        return TaskSpec(
            task_id=self.task_id,
            suite=self.suite,
            observation_dim=len(self.observation_names),
            action_dim=len(self.action_names),
            action_names=self.action_names,
            has_success=self.has_success,
            reward_type=self.reward_type,
            max_episode_steps=self.max_episode_steps,
        )

    @property
    def suite_action_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The suite's own action bounds, onto which the action box [-1, 1] maps linearly (an
        agent trained on the suite's env directly saw these)."""
        return self._scaling.low.copy(), self._scaling.high.copy()

    # --- the Gymnasium interface -------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        if seed is None:
            seed, self._pending_seed = self._pending_seed, None
        else:
            self._pending_seed = None
        super().reset(seed=seed)
        if seed is not None:
            self.action_space.seed(seed)
        self._elapsed_steps = 0
        observation, info = self._reset_suite(seed)
        return self._flat(observation), info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        suite_action = self._scaling.to_suite(action)
        observation, reward, terminated, truncated, info = self._step_suite(suite_action)
        self._elapsed_steps += 1
        if self.max_episode_steps is not None and self._elapsed_steps >= self.max_episode_steps:
            truncated = True
        info.setdefault(REWARD_COMPONENTS_KEY, {})
        if self.has_success:
            info[SUCCESS_KEY] = bool(info[SUCCESS_KEY])
        return self._flat(observation), float(reward), bool(terminated), bool(truncated), info

    def render(self) -> np.ndarray:
        if self.render_mode != "rgb_array":
            raise RuntimeError(
                f"{self.task_id} was made with render=False; pass render=True to make()"
            )
        return self._render_suite()

    @property
    def reward_terms(self) -> RewardTerms | None:
        """The terms of the reward where the task declares them (a suite's table, checked
        against its reward in tests/envs); None where it declares none."""
        return None

    # --- MuJoCo access and replay ---------------------------------------------------------------

    @property
    def simulator(self) -> Simulator | None:
        """The physics engine: "mujoco" (`model` / `data` are the MjModel / MjData, which the
        MuJoCo renderer and the 3D scene need), "pybullet" (panda-gym: no MjModel; replay through
        body and joint states), or None (no physics state, e.g. Gymnasium's classic control)."""
        return "mujoco" if self.model is not None else None

    @property
    @abc.abstractmethod
    def model(self) -> Any:
        """The `mujoco.MjModel` (None for suites that do not run on MuJoCo)."""

    @property
    @abc.abstractmethod
    def data(self) -> Any:
        """The `mujoco.MjData` (None for suites that do not run on MuJoCo)."""

    def get_physics_state(self) -> PhysicsState:
        return PhysicsState.capture(self.model, self.data, **self._state_extras())

    def set_physics_state(self, state: PhysicsState) -> np.ndarray:
        """Restore a recorded state within this episode's task; returns the observation it gives."""
        state.apply(self.model, self.data)
        return self._flat(self._restore_extras(state))

    # --- hooks for each suite -------------------------------------------------------------------

    @abc.abstractmethod
    def _reset_suite(self, seed: int | None) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset the wrapped env (re-seeding it when `seed` is given)."""

    @abc.abstractmethod
    def _step_suite(
        self, action: np.ndarray
    ) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Step with an action in suite units; info carries SUCCESS_KEY when has_success."""

    @abc.abstractmethod
    def _render_suite(self) -> np.ndarray: ...

    def _state_extras(self) -> dict[str, np.ndarray | None]:
        """Task state outside MjData that the observation depends on."""
        return {}

    @abc.abstractmethod
    def _restore_extras(self, state: PhysicsState) -> np.ndarray:
        """Restore `_state_extras` (MjData is already restored) and return the flat observation."""

    def _flat(self, observation: np.ndarray) -> np.ndarray:
        return np.asarray(observation, dtype=np.float32).reshape(-1)


def use_headless_gl() -> None:
    """Off-screen rendering without a display: EGL unless the user chose a backend already."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    if os.environ["MUJOCO_GL"] in ("egl", "osmesa"):
        os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])


def joint_position_names(model: Any, joint_ids: Sequence[int] | None = None) -> list[str]:
    """One name per qpos entry: hinge/slide joints by name, free/ball joints by component."""
    import mujoco

    names: list[str] = []
    for joint_id in range(model.njnt) if joint_ids is None else joint_ids:
        joint_name = _name(model, mujoco.mjtObj.mjOBJ_JOINT, joint_id, "joint")
        joint_type = model.jnt_type[joint_id]
        if joint_type == mujoco.mjtJoint.mjJNT_FREE:
            names += [f"{joint_name} {axis}" for axis in ("x", "y", "z", "qw", "qx", "qy", "qz")]
        elif joint_type == mujoco.mjtJoint.mjJNT_BALL:
            names += [f"{joint_name} {axis}" for axis in ("qw", "qx", "qy", "qz")]
        else:
            names.append(joint_name)
    return names


def joint_velocity_names(model: Any, joint_ids: Sequence[int] | None = None) -> list[str]:
    """One name per qvel entry (degree of freedom), suffixed with "velocity"."""
    import mujoco

    names: list[str] = []
    for joint_id in range(model.njnt) if joint_ids is None else joint_ids:
        joint_name = _name(model, mujoco.mjtObj.mjOBJ_JOINT, joint_id, "joint")
        joint_type = model.jnt_type[joint_id]
        if joint_type == mujoco.mjtJoint.mjJNT_FREE:
            axes = ("vx", "vy", "vz", "wx", "wy", "wz")
            names += [f"{joint_name} {axis}" for axis in axes]
        elif joint_type == mujoco.mjtJoint.mjJNT_BALL:
            names += [f"{joint_name} {axis}" for axis in ("wx", "wy", "wz")]
        else:
            names.append(f"{joint_name} velocity")
    return names


def actuator_names(model: Any) -> list[str]:
    """Actuator names; an unnamed actuator is called after the joint it drives."""
    import mujoco

    names = []
    for actuator_id in range(model.nu):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, actuator_id)
        if not name and model.actuator_trntype[actuator_id] == mujoco.mjtTrn.mjTRN_JOINT:
            joint_id = int(model.actuator_trnid[actuator_id, 0])
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, joint_id)
        names.append(name or f"actuator {actuator_id}")
    return names


def sensor_names(model: Any, sensor_ids: Sequence[int] | None = None) -> list[str]:
    """One name per sensordata entry; multi-dimensional sensors get x/y/z (or an index) suffixes."""
    import mujoco

    names: list[str] = []
    for sensor_id in range(model.nsensor) if sensor_ids is None else sensor_ids:
        sensor_name = _name(model, mujoco.mjtObj.mjOBJ_SENSOR, sensor_id, "sensor")
        dim = int(model.sensor_dim[sensor_id])
        # 3-dimensional MuJoCo sensors (accelerometer, gyro, force, torque, ...) are xyz vectors.
        names += (
            [f"{sensor_name} {axis}" for axis in "xyz"]
            if dim == 3
            else component_names(sensor_name, dim)
        )
    return names


def body_names(model: Any) -> list[str]:
    import mujoco

    return [_name(model, mujoco.mjtObj.mjOBJ_BODY, i, "body") for i in range(model.nbody)]


def component_names(prefix: str, dim: int) -> list[str]:
    """`prefix` alone for scalars, `prefix[i]` otherwise."""
    if dim == 1:
        return [prefix]
    return [f"{prefix}[{i}]" for i in range(dim)]


def _name(model: Any, object_type: Any, object_id: int, kind: str) -> str:
    import mujoco

    return mujoco.mj_id2name(model, object_type, object_id) or f"{kind} {object_id}"
