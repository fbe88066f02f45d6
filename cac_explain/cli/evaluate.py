"""`cac-explain evaluate RUN_OR_FOLDER ...`: replay checkpoints under the post hoc protocols."""

from __future__ import annotations

import argparse
import math


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "evaluate",
        help="replay every checkpoint with the stochastic policy and on held-out task "
        "configurations, and store the episodes in the runs",
        description="Post hoc evaluation (docs/evaluation.md). The training-time evaluation "
        "plays the deterministic policy on the run's own configuration, which under a fixed "
        "configuration is one episode however often it is repeated. `stochastic` plays the "
        "policy's own sampling there, N episodes with distinct noise seeds; `held-out` plays "
        "the deterministic policy on N configurations no run trained on (the same N for every "
        "run). Each checkpoint's episodes are stored in RUN/posthoc/ as they finish; stored ones "
        "are not run again.",
    )
    parser.add_argument("paths", nargs="+", metavar="RUN_OR_FOLDER", help="runs, or folders")
    parser.add_argument("--episodes", type=int, default=20, help="episodes per checkpoint")
    parser.add_argument("--protocol", choices=("stochastic", "held-out", "all"), default="all")
    parser.add_argument("--steps", help="comma-separated checkpoint steps (default: every one)")
    parser.add_argument("--seed", type=int, default=0, help="noise seed of the stochastic policy")
    parser.add_argument("--workers", type=int, default=2, help="processes (one thread each)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(handler=run)


def checkpoint_steps(text: str | None) -> list[int] | None:
    """`--steps`' comma-separated steps (None: every checkpoint)."""
    if text is None:
        return None
    try:
        return [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise ValueError(f"--steps takes comma-separated integers, not {text!r}") from None


def run(args: argparse.Namespace) -> int:
    import sys

    from cac_explain.explain.posthoc import plan_jobs, protocols_of, run_jobs
    from cac_explain.runs import RunStoreError, open_runs

    try:
        runs = open_runs(args.paths)
        jobs, done = plan_jobs(
            runs,
            protocols=protocols_of(args.protocol),
            episodes=args.episodes,
            steps=checkpoint_steps(args.steps),
            seed=args.seed,
        )
        if args.workers < 1:
            raise ValueError(f"--workers must be >= 1, got {args.workers}")
    except (RunStoreError, FileNotFoundError, ValueError) as error:
        print(f"cac-explain evaluate: {error}", file=sys.stderr)
        return 2
    print(
        f"{len(jobs)} checkpoint evaluations to run, {done} stored already "
        f"({args.episodes} episodes each)",
        file=sys.stderr,
    )
    if jobs:
        from tqdm import tqdm

        with tqdm(total=len(jobs), unit="checkpoint", disable=args.no_progress) as bar:
            run_jobs(jobs, workers=args.workers, progress=lambda _: bar.update())
    print(summary(runs))
    return 0


def summary(runs: list) -> str:
    """Per run and protocol: the checkpoints evaluated and the success (or return) at the last."""
    lines = [f"{'run':<28} {'protocol':<11} {'checkpoints':>11} {'last step':>10} "
             f"{'success at last':>16} {'mean return at last':>20}"]  # fmt: skip
    for run in runs:
        for protocol, rows in run.posthoc_checkpoints.groupby("protocol"):
            last = rows.iloc[-1]  # sorted by step
            no_success = math.isnan(last["successes"])  # the task has no success signal
            shown = "-" if no_success else f"{int(last['successes'])}/{int(last['episodes'])}"
            lines.append(
                f"{run.path.name:<28} {protocol:<11} {len(rows):>11} "
                f"{int(last['step']):>10} {shown:>16} {last['mean_return']:>20.1f}"
            )
    return "\n".join(lines)
