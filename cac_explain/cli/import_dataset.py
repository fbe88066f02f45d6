"""`cac-explain import-dataset FILE RUN_DIR`: a log of transitions as a run, weights per window."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cac_explain.cli._help import DefaultsHelpFormatter


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "import-dataset",
        help="read a log of (state, action, reward) transitions (.npz, .csv, .parquet) as a "
        "run: causal weights per window of N_c transitions in the data's order",
        description="Import a log of transitions (docs/import.md): .npz arrays observations, "
        "actions, rewards; or .csv/.parquet columns obs_*, act_*, reward; optional reward "
        "terms term_* (arrays or columns). Every window of N_c transitions in the file's order "
        "(or every value of --group-by) is fitted by the trainer's causal step. The data has "
        "no policy: the run has weights, bands and stages, no scene or interventional check.",
        formatter_class=DefaultsHelpFormatter,
    )
    parser.add_argument("source", type=Path, help="the file of transitions")
    parser.add_argument("run_dir", type=Path, help="the run directory to create (must not exist)")
    parser.add_argument("--task", help="the task whose dimension names to use (sizes must match)")
    parser.add_argument(
        "--columns",
        help="where the fields are when the conventions do not find them: "
        "observations=KEY_OR_PREFIX,actions=KEY_OR_PREFIX,rewards=NAME",
    )
    parser.add_argument("--window", type=int, default=5000, help="N_c, transitions per window")
    parser.add_argument(
        "--group-by", help="a column of increasing whole numbers (a checkpoint or epoch id): "
        "one window per value, stored at that value"
    )  # fmt: skip
    parser.add_argument("--seed", type=int, default=0, help="seed of the bootstrap resamples")
    parser.add_argument("--no-progress", action="store_true", help="no progress line")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from cac_explain.envs import UnknownTaskError
    from cac_explain.importers.dataset import Columns, DatasetFormatError, import_dataset
    from cac_explain.runs import RunStoreError

    def progress(step: int) -> None:
        if not args.no_progress:
            print(f"\rwindows up to transition {step:,}", end="", file=sys.stderr, flush=True)

    try:
        path = import_dataset(
            args.source,
            args.run_dir,
            task_id=args.task,
            columns=Columns.parse(args.columns),
            window=args.window,
            group_by=args.group_by,
            seed=args.seed,
            progress=progress,
        )
    except (DatasetFormatError, UnknownTaskError, RunStoreError, FileNotFoundError) as error:
        print(f"\ncac-explain import-dataset: {error}", file=sys.stderr)
        return 2
    if not args.no_progress:
        print(file=sys.stderr)
    print(path)
    return 0
