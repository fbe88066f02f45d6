"""`cac-explain import-sb3 CHECKPOINTS... RUN_DIR --task TASK_ID`: Stable-Baselines3 checkpoints
as a run, with causal weights computed post hoc from each checkpoint's own rollouts."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cac_explain.cli._help import DefaultsHelpFormatter


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "import-sb3",
        help="read Stable-Baselines3 checkpoints (SAC, TD3, PPO) as a run, weights post hoc",
        description="Import the .zip checkpoints that SB3's CheckpointCallback writes "
        "(rl_model_<steps>_steps.zip; its .pkl files are not read) without unpickling "
        "anything: each checkpoint's policy is rolled out in TASK for N_c steps, its causal "
        "weights fitted as a CAC run's causal step fits them, and it is evaluated as our runs "
        "are. The weights were not applied in training. See docs/import.md.",
        formatter_class=DefaultsHelpFormatter,
    )
    parser.add_argument(
        "checkpoints", nargs="+", type=Path, help="a folder of SB3 checkpoints, or .zip files"
    )
    parser.add_argument("run_dir", type=Path, help="the run directory to create (must not exist)")
    parser.add_argument(
        "--task", required=True, help="the task the agent was trained on (see cac-explain tasks)"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the rollouts and evaluations")
    parser.add_argument(
        "--causal-samples", type=int, help="N_c, transitions per checkpoint (default: Table 1's)"
    )
    parser.add_argument(
        "--eval-episodes", type=int, help="evaluation episodes per checkpoint (default: ours)"
    )
    parser.add_argument(
        "--td3-noise",
        type=float,
        default=0.1,
        help="TD3: the Gaussian noise, in action units, added to its actor while rolling out",
    )
    parser.add_argument(
        "--obs-stats",
        type=Path,
        metavar="NPZ",
        help="VecNormalize's observation statistics, exported once with SB3 (docs/import.md), "
        "for an agent trained under VecNormalize",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from cac_explain.envs import UnknownTaskError
    from cac_explain.importers.sb3 import SB3FormatError, import_sb3
    from cac_explain.runs import RunStoreError

    bar = None

    def progress(done: int, total: int, step: int) -> None:
        nonlocal bar
        if args.no_progress:
            return
        if bar is None:
            bar = tqdm(total=total, unit="checkpoint", file=sys.stderr)
        bar.n = done
        bar.set_postfix_str(f"step {step:,}")
        bar.refresh()

    try:
        path = import_sb3(
            args.checkpoints,
            args.run_dir,
            task_id=args.task,
            seed=args.seed,
            causal_samples=args.causal_samples,
            eval_episodes=args.eval_episodes,
            td3_noise=args.td3_noise,
            obs_stats=args.obs_stats,
            progress=progress,
        )
    except (SB3FormatError, UnknownTaskError, RunStoreError, FileNotFoundError) as error:
        print(f"cac-explain import-sb3: {error}", file=sys.stderr)
        return 2
    finally:
        if bar is not None:
            bar.n = bar.total
            bar.close()
    print(path)
    return 0
