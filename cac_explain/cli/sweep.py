"""`cac-explain sweep`: tasks x algorithms x seeds (x a G.2 study) as Ray tasks, into one folder."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from cac_explain.cli._choices import LazyChoices
from cac_explain.cli._help import DefaultsHelpFormatter


def _names(text: str) -> list[str]:
    return [name.strip() for name in text.split(",") if name.strip()]


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "sweep",
        help="train a grid of runs (tasks x algorithms x seeds) on a local or joined Ray cluster",
        description=(
            "Train every combination of --tasks, --algos and --seeds (and of a study's points) "
            "as Ray tasks, each an ordinary run directory under --out, listed in --out/sweep.json. "
            "Re-running the same command skips finished trials and resumes the others from their "
            "checkpoints. Exit status 1 if a trial failed after its retries. See docs/sweep.md."
        ),
        formatter_class=DefaultsHelpFormatter,
    )
    parser.add_argument(
        "--tasks", type=_names, required=True, help="comma-separated task ids (see `tasks`)"
    )
    parser.add_argument("--algos", type=_names, default="cac,sac,td3", help="comma-separated")
    parser.add_argument("--seeds", type=int, required=True, help="N: seeds 0 .. N-1")
    parser.add_argument("--steps", type=int, help="env steps of each trial (preset: 1000000)")
    parser.add_argument(
        "--preset",
        type=_names,
        default="paper",
        help="a preset of `train` (paper, fast, pytorch-sac, pytorch-sac-fast); several, "
        "comma-separated, are one more axis of the grid",
    )
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a TrainConfig field for every trial, e.g. eval_every=5000 or agent.hidden_sizes="
        "[64,64] (values are JSON where they parse); repeatable",
    )
    parser.add_argument(
        "--study",
        metavar="STUDY",
        choices=LazyChoices("cac_explain.sweep.grid", "STUDIES"),
        help="one of %(choices)s: the paper's G.2 ablations; nc-i: N_c x I in {2500, 5000, "
        "10000}^2, causal-method: every causal discovery method. Study points apply to CAC; "
        "SAC and TD3 trials run once as baselines",
    )
    parser.add_argument("--out", type=Path, required=True, help="the sweep directory")
    parser.add_argument("--name", help="the sweep's name in sweep.json (default: --out's name)")
    parser.add_argument(
        "--address",
        help="join this Ray cluster (`auto`, host:port, ray://host:10001) instead of starting a "
        "local instance; --out must then be a folder every node sees",
    )
    parser.add_argument("--max-retries", type=int, default=2, help="retries of a failed trial")
    parser.add_argument(
        "--cpus-per-trial", type=float, default=1.0, help="Ray CPUs (and torch threads) per trial"
    )
    parser.add_argument(
        "--progress-every", type=float, default=30.0, help="seconds between progress lines"
    )
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from cac_explain.extras import require

    require("sweep", "a sweep")  # before Ray is imported: one line, exit 2
    from cac_explain.envs import UnknownTaskError
    from cac_explain.runs import RunStoreError
    from cac_explain.sweep import expand_grid, parse_set, study_variants

    try:
        overrides = parse_set(args.set)
        if args.steps is not None:
            overrides["total_steps"] = args.steps
        if args.seeds <= 0:
            raise ValueError(f"--seeds must be positive, got {args.seeds}")
        seeds = list(range(args.seeds))
        trials = expand_grid(
            args.tasks, args.algos, seeds, preset=args.preset, overrides=overrides, study=args.study
        )
    except (UnknownTaskError, ValueError) as error:
        print(f"cac-explain sweep: {error}", file=sys.stderr)
        return 2
    grid = {
        "tasks": args.tasks,
        "algos": args.algos,
        "seeds": seeds,
        "preset": args.preset[0] if len(args.preset) == 1 else args.preset,
        "overrides": overrides,
        "study": args.study,
        "variants": [
            {"label": v.label, "overrides": v.overrides} for v in study_variants(args.study)
        ],
    }

    from cac_explain.sweep import SweepMismatchError, run_sweep

    try:
        result = run_sweep(
            args.out,
            trials,
            grid=grid,
            name=args.name,
            address=args.address,
            max_retries=args.max_retries,
            cpus_per_trial=args.cpus_per_trial,
            progress_every=args.progress_every,
        )
    except (SweepMismatchError, RunStoreError, ValueError) as error:
        print(f"cac-explain sweep: {error}", file=sys.stderr)
        return 2
    states = [outcome.state for outcome in result.outcomes.values()]
    print(
        json.dumps(
            {
                "sweep": str(result.path),
                "trials": len(states),
                **{state: states.count(state) for state in sorted(set(states))},
                "wall_seconds": round(result.wall_seconds, 1),
            }
        )
    )
    if result.failed:
        print(f"{len(result.failed)} trial(s) failed:", file=sys.stderr)
        for outcome in result.failed:
            print(
                f"  {outcome.trial_id} ({outcome.attempts} attempts): {outcome.errors[-1]}",
                file=sys.stderr,
            )
        return 1
    if result.interrupted:
        print("interrupted; re-run the same command to resume", file=sys.stderr)
        return 130
    return 0
