"""`cac-explain export RUN ...`: data, figures, recordings and videos of a run."""

from __future__ import annotations

import argparse
import sys
from typing import TYPE_CHECKING

from cac_explain.cli._help import DefaultsHelpFormatter
from cac_explain.export.formats import FILE_FORMATS, WHATS, formats_in_words

if TYPE_CHECKING:
    from cac_explain.runs import Run


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "export",
        help="export a run's timeline, curves, stages or a rollout (CSV, Parquet, PDF, rrd, MP4)",
        description="Export part of a run (docs/export.md). Each kind and its formats, the "
        f"first its default: {formats_in_words()}. timeline and curves as tables: long format "
        "(step, dimension, kind, weight, coefficient) or --layout wide; as pdf | svg | png: the "
        "paper figure; rrd: the run as a Rerun recording; ace-csv: ACE's causal_weight.csv. "
        "stages as pdf | svg | png | mp4 | gif: a filmstrip (each stage's checkpoint rolled out, "
        "its weights beside). rollout: a checkpoint's episode with the weights beside it (rrd: "
        "the run plus the rollout on an env_step timeline). tensorboard: every record of the run "
        "as TensorBoard scalars in the folder --out (the [tensorboard] extra). group: the run's "
        "group (the runs of its task and variant in its folder, one per seed): mean weights with "
        "their band, each seed's line, stages marked 'k/n' seeds, success over seeds; as a table "
        "per step and dimension the mean, band and each seed; txt its stages in words.",
        formatter_class=DefaultsHelpFormatter,
    )
    parser.add_argument("run", help="the run directory")
    parser.add_argument("--what", choices=WHATS, default="timeline", help="what to export")
    parser.add_argument(
        "--format",
        dest="fmt",
        choices=tuple(FILE_FORMATS),
        help="the file format (default: per --what)",
    )
    parser.add_argument("--step", type=int,
                        help="rollout: the checkpoint to roll out (default: the last)")  # fmt: skip
    parser.add_argument(
        "--out",
        help="file to write (a folder for tensorboard); '-' writes to stdout (default: "
        "<run>-<what>.<format>, <run>-tensorboard)",
    )
    parser.add_argument("--size", choices=("single", "double"), default="single",
                        help="figure width: one column or the full text width")  # fmt: skip
    parser.add_argument("--layout", choices=("long", "wide"), default="long",
                        help="data tables: one row per (step, dimension) or per step")  # fmt: skip
    parser.set_defaults(handler=run_export)


def run_export(args: argparse.Namespace) -> int:
    from cac_explain import open_run
    from cac_explain.export import default_out, export
    from cac_explain.export.formats import DEFAULT_FORMATS, FOLDER_FORMATS
    from cac_explain.extras import MissingExtraError
    from cac_explain.runs import RunStoreError

    to_stdout = args.out == "-"
    try:
        run = open_run(args.run)
        if args.step is not None:
            _check_step(run, args.what, args.step)
        fmt = args.fmt or DEFAULT_FORMATS[args.what]
        if to_stdout and fmt in FOLDER_FORMATS:
            raise ValueError(f"{fmt} writes a folder of files, not a stream: name it with --out")
        out = None if to_stdout else args.out or default_out(run, args.what, fmt, size=args.size)
        result = export(
            run, args.what, fmt, out, size=args.size, layout=args.layout, step=args.step
        )
    except (RunStoreError, ValueError, LookupError, FileNotFoundError, MissingExtraError) as error:
        print(f"cac-explain export: {error}", file=sys.stderr)
        return 2
    if to_stdout:
        sys.stdout.buffer.write(result)
    else:
        print(result)
    return 0


def _check_step(run: Run, what: str, step: int) -> None:
    """--step names a rollout's checkpoint: refused elsewhere (it would be ignored) and where no
    checkpoint was saved at it, naming the nearest ones (a silent snap would export a policy
    the user did not ask for)."""
    if what != "rollout":
        raise ValueError(f"--step picks a rollout's checkpoint; --what {what} takes no step")
    steps = [saved for saved, _ in run.checkpoints]
    if step in steps:
        return
    if not steps:
        raise ValueError(f"{run.path} has no policy checkpoint to roll out")
    before = [saved for saved in steps if saved < step]
    after = [saved for saved in steps if saved > step]
    nearest = [*before[-1:], *after[:1]]
    raise ValueError(
        f"{run.path} has no checkpoint at step {step:,}; the nearest "
        f"{'is' if len(nearest) == 1 else 'are'} {' and '.join(f'{s:,}' for s in nearest)} "
        f"({len(steps)} checkpoints, {steps[0]:,} to {steps[-1]:,})"
    )
