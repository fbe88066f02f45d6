"""Task ids `SUITE/NAME`: which module builds them, the static catalog, and lookup errors."""

from __future__ import annotations

import difflib
import importlib
from dataclasses import dataclass

from cac_explain.envs.base import TASK_VARIATIONS, RewardTerms, Task, TaskSpec


@dataclass(frozen=True)
class Suite:
    """A task suite: the module with `make(name, seed=, render=)` and `task_ids()`, imported on
    demand so that one suite's import cost (or absence) never touches the others, and whether
    its `make` takes a `task_variation` (the others re-draw every reset and ignore it)."""

    module: str
    task_variation: bool = False


# Suite prefix (the SUITE of SUITE/NAME) -> its row; a new suite is one row (docs/extending.md).
SUITES: dict[str, Suite] = {
    "metaworld": Suite("cac_explain.envs.metaworld", task_variation=True),
    "dmc": Suite("cac_explain.envs.dmc"),
    "gym": Suite("cac_explain.envs.gym_mujoco"),
    "robotics": Suite("cac_explain.envs.robotics"),
    "panda": Suite("cac_explain.envs.panda"),
}


class UnknownTaskError(KeyError):
    """A task id that no suite knows; `suggestions` holds the closest known ids."""

    def __init__(self, task_id: str, suggestions: list[str]) -> None:
        self.task_id = task_id
        self.suggestions = suggestions
        hint = f"; did you mean {', '.join(suggestions)}?" if suggestions else ""
        self.message = (
            f"unknown task id {task_id!r}{hint} (ids are SUITE/NAME with SUITE one of "
            f"{', '.join(SUITES)}; `cac-explain tasks` lists them)"
        )
        super().__init__(self.message)

    def __str__(self) -> str:
        # KeyError would print the message quoted, as if it were the missing key.
        return self.message


def make(
    task_id: str,
    *,
    seed: int | None = None,
    render: bool = False,
    max_episode_steps: int | None = None,
    task_variation: str = "fixed",
) -> Task:
    """Build a task: `seed` seeds its first reset and action space, `render` enables rgb_array,
    `max_episode_steps` replaces the suite's episode limit (None keeps it). On Meta-World,
    `task_variation="fixed"` (the suite's own default) draws one configuration from `seed` and
    keeps it for every episode; `"per-episode"` draws a new one at each seeded reset."""
    suite, _, name = task_id.partition("/")
    if suite not in SUITES or not name:
        raise _unknown(task_id)
    if max_episode_steps is not None and max_episode_steps < 1:
        raise ValueError(f"max_episode_steps must be >= 1, got {max_episode_steps}")
    if task_variation not in TASK_VARIATIONS:
        raise ValueError(f"task_variation must be one of {TASK_VARIATIONS}, got {task_variation!r}")
    module = importlib.import_module(SUITES[suite].module)
    options = {"task_variation": task_variation} if SUITES[suite].task_variation else {}
    try:
        task = module.make(name, seed=seed, render=render, **options)
    except KeyError as error:
        if isinstance(error, UnknownTaskError):
            raise
        raise _unknown(task_id) from None
    if max_episode_steps is not None:
        task.max_episode_steps = int(max_episode_steps)
    return task


def list_tasks() -> list[TaskSpec]:
    """Every listed task, from the static catalog file (no env is built)."""
    from cac_explain.envs.catalog import load_catalog

    return load_catalog()


def task_spec(task_id: str) -> TaskSpec:
    """The catalog row of a listed task; other registered `gym/` ids are built to describe them."""
    for spec in list_tasks():
        if spec.task_id == task_id:
            return spec
    task = make(task_id)
    try:
        return task.task_spec
    finally:
        task.close()


def declared_reward_terms(task_id: str) -> RewardTerms | None:
    """The reward terms `task_id` declares (`Task.reward_terms`), read from its suite's table
    without building the task (a suite module's `reward_terms(name)`; a suite without one
    declares none). UnknownTaskError for an id of no suite."""
    suite, _, name = task_id.partition("/")
    if suite not in SUITES or not name:
        raise _unknown(task_id)
    terms = getattr(importlib.import_module(SUITES[suite].module), "reward_terms", None)
    return None if terms is None else terms(name)


def listed_task_ids() -> list[str]:
    """The ids of every listed task, from the suite modules' own lists (no suite is imported)."""
    ids: list[str] = []
    for suite in SUITES.values():
        ids += importlib.import_module(suite.module).task_ids()
    return ids


def _unknown(task_id: str) -> UnknownTaskError:
    known = listed_task_ids()
    close = difflib.get_close_matches(task_id, known, n=5, cutoff=0.6)
    if not close:
        # A bare name ("hammer-v3") or a wrong suite prefix: match on the part after the slash.
        name = task_id.rpartition("/")[2]
        by_name = {known_id.partition("/")[2]: known_id for known_id in known}
        close = [
            by_name[match] for match in difflib.get_close_matches(name, by_name, n=5, cutoff=0.6)
        ]
    return UnknownTaskError(task_id, close)
