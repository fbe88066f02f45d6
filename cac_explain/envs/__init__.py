"""Tasks with names: Meta-World, DeepMind Control, Gymnasium MuJoCo, Gymnasium-Robotics, panda-gym.

`make("metaworld/hammer-v3", seed=0)` gives a `Task`: a Gymnasium env with float32 flat
observations, actions in [-1, 1], `action_names` / `observation_names`, `info["success"]` where
the suite has one, `info["reward_components"]`, the MuJoCo `model` / `data`, and
`get_physics_state` / `set_physics_state` for replays.
See docs/tasks.md for the id scheme and the observation layouts.
"""

from cac_explain.envs.base import (
    REWARD_COMPONENTS_KEY,
    SUCCESS_KEY,
    TASK_VARIATIONS,
    PhysicsState,
    RewardTerms,
    Task,
    TaskSpec,
)
from cac_explain.envs.registry import (
    UnknownTaskError,
    declared_reward_terms,
    list_tasks,
    make,
    task_spec,
)

__all__ = [
    "REWARD_COMPONENTS_KEY",
    "SUCCESS_KEY",
    "TASK_VARIATIONS",
    "PhysicsState",
    "RewardTerms",
    "Task",
    "TaskSpec",
    "UnknownTaskError",
    "declared_reward_terms",
    "list_tasks",
    "make",
    "task_spec",
]
