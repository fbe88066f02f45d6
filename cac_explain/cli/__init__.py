"""The `cac-explain` command line: one module per sub-command, each with `register(subparsers)`."""

from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import sys
from collections.abc import Sequence

from cac_explain import __version__


def command_modules() -> list[str]:
    """Every module of this package is one sub-command (it defines `register(subparsers)`).
    Their top-level imports stay light: the heavy ones happen inside the command's handler, so
    `cac-explain tasks` never pays for torch or FastAPI."""
    return sorted(
        f"{__name__}.{module.name}"
        for module in pkgutil.iter_modules(__path__)
        if not module.name.startswith("_")
    )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="cac-explain",
        description="Train Causal Actor-Critic agents and explain their causal action weights.",
    )
    parser.add_argument("--version", action="version", version=f"cac-explain {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module_name in command_modules():
        importlib.import_module(module_name).register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    from cac_explain.extras import MissingExtraError

    try:
        return int(args.handler(args) or 0)
    except MissingExtraError as error:
        print(f"cac-explain {args.command}: {error}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # The reader went away (`cac-explain tasks | head`): stop quietly, as Python's docs
        # advise, pointing stdout at devnull so the interpreter's final flush cannot fail too.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 1


if __name__ == "__main__":
    sys.exit(main())
