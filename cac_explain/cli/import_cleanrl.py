"""`cac-explain import-cleanrl MODEL... RUN_DIR --task TASK_ID --steps N,...`: CleanRL's saved
models (TD3, DDPG, PPO) as a run, with causal weights computed post hoc from each model's own
rollouts."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cac_explain.cli._help import DefaultsHelpFormatter


def step_list(text: str) -> list[int]:
    """`--steps 300000,1000000` as [300000, 1000000]."""
    try:
        return [int(part) for part in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r}: whole numbers separated by commas, one per MODEL"
        ) from None


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "import-cleanrl",
        help="read CleanRL's saved models (TD3, DDPG, PPO) as a run, weights post hoc",
        description="Import the .cleanrl_model files that CleanRL's td3_continuous_action.py, "
        "ddpg_continuous_action.py and ppo_continuous_action.py write with --save-model "
        "(sac_continuous_action.py saves none), read with torch.load(weights_only=True), never "
        "unpickled: each model's policy is rolled out in TASK for N_c steps, its causal weights "
        "fitted as a CAC run's causal step fits them, and it is evaluated as our runs are. The "
        "weights were not applied in training. See docs/import.md.",
        formatter_class=DefaultsHelpFormatter,
    )
    parser.add_argument(
        "models", nargs="+", type=Path, metavar="MODEL", help="a .cleanrl_model file"
    )
    parser.add_argument("run_dir", type=Path, help="the run directory to create (must not exist)")
    parser.add_argument(
        "--task", required=True, help="the task the agent was trained on (see cac-explain tasks)"
    )
    parser.add_argument(
        "--steps",
        type=step_list,
        required=True,
        metavar="N,...",
        help="the env step each MODEL was saved at, in the MODELs' order (CleanRL records none: "
        "its --total-timesteps)",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the rollouts and evaluations")
    parser.add_argument(
        "--causal-samples", type=int, help="N_c, transitions per model (default: Table 1's)"
    )
    parser.add_argument(
        "--eval-episodes", type=int, help="evaluation episodes per model (default: ours)"
    )
    parser.add_argument(
        "--exploration-noise",
        type=float,
        default=0.1,
        help="TD3, DDPG: the Gaussian noise, in units of action_scale, added to the actor while "
        "rolling out (CleanRL's own --exploration-noise)",
    )
    parser.add_argument(
        "--obs-stats",
        type=Path,
        action="append",
        metavar="NPZ",
        help="PPO: NormalizeObservation's mean and var, written once in CleanRL's process "
        "(docs/import.md); one per MODEL, in the MODELs' order",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from cac_explain.envs import UnknownTaskError
    from cac_explain.importers.cleanrl import CleanRLFormatError, import_cleanrl
    from cac_explain.runs import RunStoreError

    bar = None

    def progress(done: int, total: int, step: int) -> None:
        nonlocal bar
        if args.no_progress:
            return
        if bar is None:
            bar = tqdm(total=total, unit="model", file=sys.stderr)
        bar.n = done
        bar.set_postfix_str(f"step {step:,}")
        bar.refresh()

    try:
        path = import_cleanrl(
            args.models,
            args.run_dir,
            task_id=args.task,
            steps=args.steps,
            seed=args.seed,
            causal_samples=args.causal_samples,
            eval_episodes=args.eval_episodes,
            exploration_noise=args.exploration_noise,
            obs_stats=args.obs_stats or (),
            progress=progress,
        )
    except (CleanRLFormatError, UnknownTaskError, RunStoreError) as error:
        # KeyError's str() quotes its message: UnknownTaskError says it plainly in `message`.
        message = error.message if isinstance(error, UnknownTaskError) else error
        print(f"cac-explain import-cleanrl: {message}", file=sys.stderr)
        return 2
    finally:
        if bar is not None:
            bar.n = bar.total
            bar.close()
    print(path)
    return 0
