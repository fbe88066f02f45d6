"""`cac-explain import-ace CSV RUN_DIR`: the official ACE code's causal_weight.csv as a run."""

from __future__ import annotations

import argparse
import sys


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "import-ace",
        help="read the official ACE code's causal_weight.csv as a run directory",
        description="Write an ACE causal_weight.csv (columns 'Time Step', 'Causal Weights') as "
        "a new run directory that `cac-explain export` and the dashboard read.",
    )
    parser.add_argument("csv", help="the causal_weight.csv file")
    parser.add_argument("run_dir", help="the run directory to create (must not exist)")
    parser.add_argument("--task", help="task id whose action names to use (see cac-explain tasks)")
    parser.add_argument(
        "--action-names", help="comma-separated action names (default: from --task, else a0..aN)"
    )
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from cac_explain.importers.ace import AceFormatError, import_ace_csv

    names = [name.strip() for name in args.action_names.split(",")] if args.action_names else None
    try:
        path = import_ace_csv(args.csv, args.run_dir, task_id=args.task, action_names=names)
    except (AceFormatError, ValueError, LookupError, FileNotFoundError) as error:
        print(f"cac-explain import-ace: {error}", file=sys.stderr)
        return 2
    print(path)
    return 0
