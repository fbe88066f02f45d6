"""Regenerate `catalog.json`, the static task table behind `list_tasks()` and `cac-explain tasks`.

Run `python -m cac_explain.envs.catalog` after adding tasks or upgrading a suite. The file is data:
one line per task, and every distinct tuple of action names once (tasks refer to it by index).
The envs tests check one task per suite against its env in the default suite, every task under
`-m slow`.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from cac_explain.envs.base import TaskSpec

CATALOG_PATH = Path(__file__).with_name("catalog.json")
_FIELDS = ("id", "suite", "observation_dim", "action_dim", "action_names", "has_success",
           "reward_type", "max_episode_steps")  # fmt: skip


def build_catalog(task_ids: list[str] | None = None) -> list[TaskSpec]:
    """The specs of `task_ids` (default: every listed task), read off the envs themselves."""
    from cac_explain.envs.registry import listed_task_ids, make

    specs = []
    for task_id in listed_task_ids() if task_ids is None else task_ids:
        task = make(task_id)
        specs.append(task.task_spec)
        task.close()
    return specs


def render_catalog(specs: list[TaskSpec]) -> str:
    """The file's text: a header, the distinct action-name tuples, then one task per line."""
    names: list[tuple[str, ...]] = list(dict.fromkeys(spec.action_names for spec in specs))
    lines = [
        "{",
        '"generated_by": "python -m cac_explain.envs.catalog",',
        f'"fields": {json.dumps(_FIELDS)},',
        '"action_names": [',
        ",\n".join(json.dumps(list(entry)) for entry in names),
        "],",
        '"tasks": [',
        ",\n".join(
            json.dumps(
                [
                    spec.task_id,
                    spec.suite,
                    spec.observation_dim,
                    spec.action_dim,
                    names.index(spec.action_names),
                    spec.has_success,
                    spec.reward_type,
                    spec.max_episode_steps,
                ]
            )
            for spec in specs
        ),
        "]",
        "}",
    ]
    return "\n".join(lines) + "\n"


def load_catalog(path: Path = CATALOG_PATH) -> list[TaskSpec]:
    document = json.loads(path.read_text())
    if tuple(document["fields"]) != _FIELDS:
        raise ValueError(f"{path} has fields {document['fields']}, expected {list(_FIELDS)}")
    names = [tuple(entry) for entry in document["action_names"]]
    return [
        TaskSpec(task_id, suite, obs_dim, act_dim, names[name_index], success, reward, limit)
        for task_id, suite, obs_dim, act_dim, name_index, success, reward, limit in document[
            "tasks"
        ]
    ]


def main() -> int:
    CATALOG_PATH.write_text(render_catalog(build_catalog()))
    print(f"wrote {CATALOG_PATH}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
