"""Recorded rollouts: a checkpoint's deterministic episode, with the physics state of every frame.

Frame `i` is the state in which the policy chose `actions[i]`: `observations[i]` is what it saw,
`rewards[i]` and `reward_components[...][i]` what that action earned. Replaying frame `i` restores
`state(i)` into a task reset with `reset_seed` (Meta-World places objects model-side at reset).
"""

from __future__ import annotations

import datetime
import hashlib
import json
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cac_explain.envs.base import PhysicsState
from cac_explain.numbers import finite_or_none
from cac_explain.rendering.errors import CorruptRolloutError

FORMAT = "cac-explain/rollout"
FORMAT_VERSION = 1
TENSORS_FILE = "rollout.safetensors"
INFO_FILE = "rollout.json"

# PhysicsState fields stored per frame; `goal` and `previous_frame` only where the task has them.
STATE_FIELDS: tuple[str, ...] = (
    "time",
    "qpos",
    "qvel",
    "act",
    "ctrl",
    "mocap_pos",
    "mocap_quat",
    "goal",
    "previous_frame",
)
_OPTIONAL_STATE_FIELDS = ("goal", "previous_frame")
_STATE_PREFIX = "state."
_COMPONENT_PREFIX = "reward_component."


@dataclass
class Rollout:
    """One recorded episode; every per-step array has `length` rows."""

    task_id: str
    checkpoint_step: int
    episode: int
    run_seed: int
    reset_seed: int
    action_names: list[str]
    observations: np.ndarray  # (T, obs_dim) float32
    actions: np.ndarray  # (T, A) float32
    rewards: np.ndarray  # (T,) float64
    reward_components: dict[str, np.ndarray]  # name -> (T,) float64
    success: np.ndarray | None  # (T,) bool; None where the suite has no success signal
    states: dict[str, np.ndarray]  # PhysicsState field -> (T, ...) float64
    terminated: bool
    truncated: bool
    policy_dtype: str | None = None  # the checkpoint's stored weights (None: recorded before kept)

    @property
    def length(self) -> int:
        return int(self.actions.shape[0])

    @property
    def episode_return(self) -> float:
        return float(self.rewards.sum())

    @property
    def succeeded(self) -> bool | None:
        """Meta-World's convention: success at any step; None without a success signal."""
        return None if self.success is None else bool(self.success.any())

    def state(self, index: int) -> PhysicsState:
        """The physics state of frame `index`, ready for `Task.set_physics_state`."""
        if not -self.length <= index < self.length:
            raise IndexError(f"frame {index} outside a rollout of {self.length} frames")
        row = {name: values[index] for name, values in self.states.items()}
        return PhysicsState(
            time=float(row["time"]),
            qpos=row["qpos"].copy(),
            qvel=row["qvel"].copy(),
            act=row["act"].copy(),
            ctrl=row["ctrl"].copy(),
            mocap_pos=row["mocap_pos"].copy(),
            mocap_quat=row["mocap_quat"].copy(),
            goal=row["goal"].copy() if "goal" in row else None,
            previous_frame=row["previous_frame"].copy() if "previous_frame" in row else None,
        )

    def summary(self) -> dict[str, Any]:
        """The JSON part of the files: what the rollout is, without its arrays."""
        return {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "task_id": self.task_id,
            "checkpoint_step": self.checkpoint_step,
            "episode": self.episode,
            "run_seed": self.run_seed,
            "reset_seed": self.reset_seed,
            "policy_dtype": self.policy_dtype,
            "length": self.length,
            "action_names": list(self.action_names),
            "reward_component_names": sorted(self.reward_components),
            "has_success": self.success is not None,
            "episode_return": finite_or_none(self.episode_return),
            "succeeded": self.succeeded,
            "first_success_frame": (
                None
                if self.success is None or not self.success.any()
                else int(np.argmax(self.success))
            ),
            "terminated": self.terminated,
            "truncated": self.truncated,
        }

    # ----------------------------------------------------------------------------- files

    def to_files(self, directory: str | os.PathLike[str]) -> Path:
        """Write rollout.safetensors, then rollout.json (which names the tensors' size and hash,
        so a reader can tell a complete pair from a torn one). Returns the directory."""
        from safetensors.numpy import save

        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        payload = save(self._tensors())
        _write_file(directory / TENSORS_FILE, payload)
        info = {
            **self.summary(),
            "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "tensors_file": TENSORS_FILE,
            "tensors_bytes": len(payload),
            "tensors_sha256": hashlib.sha256(payload).hexdigest(),
        }
        _write_file(directory / INFO_FILE, (json.dumps(info, indent=1) + "\n").encode())
        return directory

    @classmethod
    def from_files(cls, directory: str | os.PathLike[str]) -> Rollout:
        """Read what `to_files` wrote. A missing directory or rollout.json raises
        FileNotFoundError; anything torn, garbled or inconsistent raises CorruptRolloutError."""
        directory = Path(directory)
        info = read_info(directory)
        tensors_path = directory / TENSORS_FILE
        try:
            payload = tensors_path.read_bytes()
        except FileNotFoundError:
            raise CorruptRolloutError(tensors_path, "missing (rollout.json names it)") from None
        if len(payload) != info.get("tensors_bytes"):
            raise CorruptRolloutError(
                tensors_path, f"{len(payload)} bytes, expected {info.get('tensors_bytes')}"
            )
        if hashlib.sha256(payload).hexdigest() != info.get("tensors_sha256"):
            raise CorruptRolloutError(tensors_path, "content does not match its recorded hash")
        tensors = _load_tensors(tensors_path, payload)
        try:
            return cls._from_parts(info, tensors)
        except (KeyError, TypeError, ValueError) as error:
            raise CorruptRolloutError(directory, f"inconsistent rollout: {error}") from None

    def _tensors(self) -> dict[str, np.ndarray]:
        tensors = {
            "observations": np.ascontiguousarray(self.observations, dtype=np.float32),
            "actions": np.ascontiguousarray(self.actions, dtype=np.float32),
            "rewards": np.ascontiguousarray(self.rewards, dtype=np.float64),
        }
        if self.success is not None:
            tensors["success"] = np.ascontiguousarray(self.success, dtype=np.uint8)
        for name, values in self.reward_components.items():
            tensors[_COMPONENT_PREFIX + name] = np.ascontiguousarray(values, dtype=np.float64)
        for name, values in self.states.items():
            tensors[_STATE_PREFIX + name] = np.ascontiguousarray(values, dtype=np.float64)
        return tensors

    @classmethod
    def _from_parts(cls, info: Mapping[str, Any], tensors: Mapping[str, np.ndarray]) -> Rollout:
        length = int(info["length"])
        components = {
            name: tensors[_COMPONENT_PREFIX + name] for name in info["reward_component_names"]
        }
        states = {
            name.removeprefix(_STATE_PREFIX): values
            for name, values in tensors.items()
            if name.startswith(_STATE_PREFIX)
        }
        missing = [f for f in STATE_FIELDS if f not in states and f not in _OPTIONAL_STATE_FIELDS]
        if missing:
            raise ValueError(f"state fields missing: {missing}")
        action_names = list(info["action_names"])
        rollout = cls(
            task_id=str(info["task_id"]),
            checkpoint_step=int(info["checkpoint_step"]),
            episode=int(info["episode"]),
            run_seed=int(info["run_seed"]),
            reset_seed=int(info["reset_seed"]),
            policy_dtype=info.get("policy_dtype"),
            action_names=action_names,
            observations=tensors["observations"],
            actions=tensors["actions"],
            rewards=tensors["rewards"],
            reward_components=components,
            success=tensors["success"].astype(bool) if info["has_success"] else None,
            states=states,
            terminated=bool(info["terminated"]),
            truncated=bool(info["truncated"]),
        )
        per_step = {
            "observations": rollout.observations,
            "rewards": rollout.rewards,
            **{f"reward component {k}": v for k, v in components.items()},
            **{f"state {k}": v for k, v in states.items()},
        }
        if rollout.success is not None:
            per_step["success"] = rollout.success
        if rollout.actions.shape != (length, len(action_names)):
            raise ValueError(f"actions {rollout.actions.shape}, expected ({length}, A)")
        for name, values in per_step.items():
            if values.shape[:1] != (length,):
                raise ValueError(f"{name} has {values.shape[0]} rows, expected {length}")
        return rollout


def read_info(directory: Path) -> dict[str, Any]:
    """rollout.json of `directory`, checked for format and version (no arrays are read)."""
    info_path = directory / INFO_FILE
    text = info_path.read_bytes()  # FileNotFoundError: not recorded
    try:
        info = json.loads(text)
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise CorruptRolloutError(info_path, f"not JSON ({error})") from None
    if not isinstance(info, dict) or info.get("format") != FORMAT:
        raise CorruptRolloutError(info_path, f"not a {FORMAT} file")
    if not isinstance(info.get("format_version"), int) or info["format_version"] > FORMAT_VERSION:
        raise CorruptRolloutError(
            info_path,
            f"format version {info.get('format_version')!r}; this reader knows {FORMAT_VERSION}",
        )
    return info


def record_rollout(
    run_path: str | os.PathLike[str],
    checkpoint_step: int,
    *,
    episode: int = 0,
    max_steps: int | None = None,
    progress: Callable[[float], None] | None = None,
) -> Rollout:
    """The deterministic rollout of the policy saved at `checkpoint_step`, from the seed of the
    run's evaluation episode `episode` (episode 0 is the first episode of every evaluation).
    `progress` is told the share of the episode limit recorded so far, every 20 steps.

    `checkpoint_step` must be a step with a checkpoint (NoCheckpointError otherwise; see
    `RolloutCache.nearest_step`). The episode runs until the task ends it or `max_steps`.
    """
    from cac_explain.envs import REWARD_COMPONENTS_KEY, SUCCESS_KEY
    from cac_explain.policy_replay import replay_checkpoint

    if episode < 0:
        raise ValueError(f"episode must be >= 0, got {episode}")
    with replay_checkpoint(run_path, checkpoint_step) as replay:
        policy, task = replay.policy, replay.task
        reset_seed = replay.reset_seed(episode)
        observation, _ = task.reset(seed=reset_seed)
        limit = task.max_episode_steps if max_steps is None else max_steps
        observations, actions, rewards, successes = [], [], [], []
        states: list[PhysicsState] = []
        components: dict[str, list[float]] = {}
        terminated = truncated = False
        while not (terminated or truncated) and (limit is None or len(actions) < limit):
            states.append(task.get_physics_state())
            observations.append(observation)
            action = policy.act(observation, deterministic=True)
            observation, reward, terminated, truncated, info = task.step(action)
            actions.append(action)
            rewards.append(reward)
            successes.append(bool(info.get(SUCCESS_KEY, False)))
            for name, value in info.get(REWARD_COMPONENTS_KEY, {}).items():
                components.setdefault(name, []).append(float(value))
            if progress is not None and limit and len(actions) % 20 == 0:
                progress(len(actions) / limit)
        return Rollout(
            task_id=replay.run.task_id,
            checkpoint_step=replay.step,
            episode=episode,
            run_seed=replay.run.seed,
            reset_seed=reset_seed,
            action_names=list(task.action_names),
            observations=np.asarray(observations, dtype=np.float32),
            actions=np.asarray(actions, dtype=np.float32).reshape(len(actions), -1),
            rewards=np.asarray(rewards, dtype=np.float64),
            reward_components={k: np.asarray(v) for k, v in components.items()},
            success=np.asarray(successes, dtype=bool) if task.has_success else None,
            states=_stack_states(states),
            terminated=terminated,
            truncated=truncated,
            policy_dtype=replay.stored_dtype,
        )


def _stack_states(states: list[PhysicsState]) -> dict[str, np.ndarray]:
    stacked: dict[str, np.ndarray] = {}
    for name in STATE_FIELDS:
        values = [getattr(state, name) for state in states]
        if name in _OPTIONAL_STATE_FIELDS and (not values or any(v is None for v in values)):
            continue
        stacked[name] = np.asarray(values, dtype=np.float64)
    return stacked


def _load_tensors(path: Path, payload: bytes) -> dict[str, np.ndarray]:
    from safetensors import SafetensorError
    from safetensors.numpy import load

    try:
        return load(payload)
    except (SafetensorError, ValueError, OSError) as error:
        raise CorruptRolloutError(path, f"not a readable safetensors file ({error})") from None


def _write_file(path: Path, payload: bytes) -> None:
    # No temp-and-rename per file: rollout.json goes last and names the tensors' size and hash, so
    # a torn pair is detected on read (and RolloutCache writes into a temp directory anyway).
    with open(path, "wb") as file:
        file.write(payload)
        file.flush()
        os.fsync(file.fileno())
