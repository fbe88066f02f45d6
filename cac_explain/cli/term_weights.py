"""`cac-explain term-weights RUN_OR_FOLDER ...`: each checkpoint's reward-term weights, post hoc."""

from __future__ import annotations

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "term-weights",
        help="fit the causal weights of each reward term on every checkpoint's own "
        "exploring transitions, and store them in the runs",
        description='Post hoc reward-term weights (docs/causal.md, "Reward-term weights"). '
        "For a run whose causal steps did not fit its task's reward terms (trained before "
        "they were recorded, or imported), each checkpoint's policy is rolled out for N_c "
        "transitions as it explores and the same causal step the trainer runs fits the total "
        "reward and each term the task declares. Each fit is stored in RUN/posthoc/ as it "
        "finishes; stored ones are not run again. `open_run(RUN).term_weights` reads them "
        "(source 'post hoc').",
    )
    parser.add_argument("paths", nargs="+", metavar="RUN_OR_FOLDER", help="runs, or folders")
    parser.add_argument("--samples", type=int, help="transitions per checkpoint (default: N_c)")
    parser.add_argument("--steps", help="comma-separated checkpoint steps (default: every one)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the rollouts and resamples")
    parser.add_argument("--workers", type=int, default=2, help="processes (one thread each)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    import sys

    from cac_explain.cli.evaluate import checkpoint_steps
    from cac_explain.envs import UnknownTaskError
    from cac_explain.explain.posthoc import run_jobs
    from cac_explain.explain.term_fits import fit_and_save, plan_term_fits
    from cac_explain.runs import RunStoreError, open_runs

    try:
        if args.workers < 1:
            raise ValueError(f"--workers must be >= 1, got {args.workers}")
        runs = open_runs(args.paths)
        jobs, done = plan_term_fits(
            runs, steps=checkpoint_steps(args.steps), samples=args.samples, seed=args.seed
        )
    except (RunStoreError, FileNotFoundError, UnknownTaskError, ValueError) as error:
        print(f"cac-explain term-weights: {error}", file=sys.stderr)
        return 2
    print(f"{len(jobs)} checkpoint fits to run, {done} stored already", file=sys.stderr)
    if jobs:
        from tqdm import tqdm

        with tqdm(total=len(jobs), unit="checkpoint", disable=args.no_progress) as bar:
            run_jobs(jobs, workers=args.workers, progress=lambda _: bar.update(), work=fit_and_save)
    return 0
