"""The `cac-explain` command line: one module per sub-command, each with `register(subparsers)`."""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from cac_explain import __version__

# Sub-command modules are imported lazily, so `cac-explain tasks` never pays for torch or FastAPI.
COMMANDS: dict[str, str] = {
    "tasks": "cac_explain.cli.tasks",
    "train": "cac_explain.cli.train",
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="cac-explain",
        description="Train Causal Actor-Critic agents and explain their causal action weights.",
    )
    parser.add_argument("--version", action="version", version=f"cac-explain {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module_name in COMMANDS.values():
        importlib.import_module(module_name).register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    return int(args.handler(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
