"""`cac-explain tasks [--json] [--suite SUITE]`: the task table, read from the static catalog."""

from __future__ import annotations

import argparse

COLUMNS = ("id", "suite", "obs", "act", "success", "reward", "action names")
ACTION_NAMES_WIDTH = 80


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "tasks",
        help="list the tasks (id, suite, dims, action names, success signal, reward type)",
        description="List every task `cac_explain.envs.make` offers; `gym/` also accepts any "
        "registered Gymnasium id beyond those listed.",
    )
    parser.add_argument("--json", action="store_true", help="print a JSON list of objects")
    parser.add_argument("--suite", help="only this suite (the SUITE of SUITE/NAME)")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    import json
    import sys

    from cac_explain.envs import list_tasks
    from cac_explain.envs.registry import SUITES

    if args.suite is not None and args.suite not in SUITES:
        print(f"cac-explain tasks: no suite {args.suite!r}; the suites are {', '.join(SUITES)}",
              file=sys.stderr)  # fmt: skip
        return 2
    specs = [spec for spec in list_tasks() if args.suite in (None, spec.suite)]
    if args.json:
        print(json.dumps([spec.to_dict() for spec in specs], indent=2))
        return 0
    rows = [
        (
            spec.task_id,
            spec.suite,
            str(spec.observation_dim),
            str(spec.action_dim),
            "yes" if spec.has_success else "no",
            spec.reward_type,
            _shorten(", ".join(spec.action_names)),
        )
        for spec in specs
    ]
    widths = [max(len(row[i]) for row in [COLUMNS, *rows]) for i in range(len(COLUMNS))]
    for row in [COLUMNS, *rows]:
        cells = (cell.ljust(width) for cell, width in zip(row, widths, strict=True))
        print("  ".join(cells).rstrip())
    print(f"\n{len(rows)} tasks")
    return 0


def _shorten(text: str) -> str:
    if len(text) <= ACTION_NAMES_WIDTH:
        return text
    return text[: ACTION_NAMES_WIDTH - 3] + "..."
