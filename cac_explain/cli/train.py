"""`cac-explain train`: CAC, SAC or TD3 on a task, into a resumable run directory."""

from __future__ import annotations

import argparse
import json
import signal
import sys
from pathlib import Path

from cac_explain.cli._choices import LazyChoices
from cac_explain.cli._help import DefaultsHelpFormatter

_PAPER_DEFAULTS = (
    "paper preset (Table 1): hidden 512x2, batch 512, lr 3e-4, gamma 0.99, tau 0.005, "
    "1 update/step, target interval 2, N_c = I = 5000; fast preset: hidden 256x2, batch 256"
)


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "train",
        help="train CAC / SAC / TD3 and write a run directory",
        description=(
            "Train an agent (Algorithm 1 of the CAC paper) and write checkpoints, the "
            "causal-weight timeline and evaluation metrics to --run. "
            f"{_PAPER_DEFAULTS}. Unset options take the preset's value; the resolved "
            "configuration is printed and stored in run.json."
        ),
        formatter_class=DefaultsHelpFormatter,
    )
    parser.add_argument("task", nargs="?", help="task id, e.g. metaworld/hammer-v3 (see `tasks`)")
    parser.add_argument("--algo", choices=("cac", "sac", "td3"), default="cac")
    parser.add_argument("--steps", type=int, default=None, help="env steps (default 1000000)")
    parser.add_argument("--run", type=Path, required=True, help="run directory")
    parser.add_argument("--preset", choices=("paper", "fast"), default="paper")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--causal-interval", type=int, help="I: steps between causal steps (5000)")
    parser.add_argument("--causal-samples", type=int, help="N_c: newest transitions used (5000)")
    parser.add_argument(
        "--causal-prior",
        choices=("sink", "order", "raw"),
        help="sink: the reward is declared a sink (r_t comes after s_t, a_t); order: DirectLiNGAM "
        "orders the varying columns, reward included; raw: the ACE code's lingam on raw columns "
        "(default: sink)",
    )
    parser.add_argument(
        "--causal-method",
        metavar="METHOD",
        choices=LazyChoices("cac_explain.causal", "METHODS"),
        help="causal discovery method, one of %(choices)s (default: directlingam)",
    )
    parser.add_argument("--learning-starts", type=int, help="random-action steps first (5000)")
    parser.add_argument("--eval-every", type=int, help="E: steps between evaluations (10000)")
    parser.add_argument("--eval-episodes", type=int, help="k: deterministic episodes (10)")
    parser.add_argument("--checkpoint-every", type=int, help="C: steps between checkpoints (25000)")
    parser.add_argument("--train-log-every", type=int, help="steps between train records (1000)")
    parser.add_argument("--hidden", type=str, help="hidden sizes, e.g. 512,512")
    parser.add_argument("--batch-size", type=int, help="mini-batch size")
    parser.add_argument("--no-bf16", action="store_true", help="fp32 matmuls instead of bf16")
    parser.add_argument("--device", choices=("auto", "cpu", "cuda"), default="auto")
    parser.add_argument("--torch-threads", type=int, help="CPU intra-op threads, 0 = torch's (1)")
    parser.add_argument(
        "--resume",
        action="store_true",
        help="continue the run in --run from its newest checkpoint (start it if it does not "
        "exist); --steps then sets the new total",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from cac_explain.envs import UnknownTaskError
    from cac_explain.runs import RunStoreError
    from cac_explain.training import Trainer, preset_config

    try:
        if args.resume and (args.run / "run.json").exists():
            trainer = Trainer.resume(args.run, total_steps=args.steps)
            print(f"resuming {args.run} at step {trainer.step}", file=sys.stderr)
        else:
            if args.task is None:
                print("error: a task id is needed to start a run", file=sys.stderr)
                return 2
            trainer = Trainer(_config_from_args(args, preset_config), args.run)
        print(json.dumps(trainer.config.to_dict(), indent=1), file=sys.stderr)
        # SIGTERM and SIGINT (which a shell ignores in background jobs unless reset) finish the
        # current step and checkpoint it.
        for signum in (signal.SIGTERM, signal.SIGINT):
            signal.signal(signum, lambda *_: trainer.request_stop())
        with _progress_bar(trainer, enabled=not args.no_progress):
            result = trainer.run()
    except (UnknownTaskError, RunStoreError, ValueError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(
            f"interrupted; checkpointed, continue with --resume --run {args.run}", file=sys.stderr
        )
        return 130
    if result.interrupted:
        print(
            f"stopped at step {result.steps}, checkpointed; continue with --resume", file=sys.stderr
        )
        return 130
    summary = {
        "run": str(result.run_dir),
        "steps": result.steps,
        "wall_seconds": round(result.wall_seconds, 1),
        "causal_seconds": round(result.causal_seconds, 2),
        "last_eval": result.last_eval
        and {k: result.last_eval[k] for k in ("mean_return", "success_rate")},
    }
    print(json.dumps(summary))
    return 0


def _config_from_args(args: argparse.Namespace, preset_config):
    agent: dict = {}
    if args.hidden:
        agent["hidden_sizes"] = [int(h) for h in args.hidden.split(",")]
    if args.batch_size:
        agent["batch_size"] = args.batch_size
    if args.no_bf16:
        agent["bf16"] = False
    return preset_config(
        args.preset,
        task_id=args.task,
        algo=args.algo,
        total_steps=args.steps,
        seed=args.seed,
        causal_interval=args.causal_interval,
        causal_samples=args.causal_samples,
        causal_prior=args.causal_prior,
        causal_method=args.causal_method,
        learning_starts=args.learning_starts,
        eval_every=args.eval_every,
        eval_episodes=args.eval_episodes,
        checkpoint_every=args.checkpoint_every,
        train_log_every=args.train_log_every,
        device=args.device,
        torch_threads=args.torch_threads,
        agent=agent,
    )


class _progress_bar:
    """tqdm bar fed by the trainer's progress reports: steps, steps/s, success, weights by name."""

    def __init__(self, trainer, enabled: bool) -> None:
        self.trainer, self.enabled, self.bar = trainer, enabled, None

    def __enter__(self) -> _progress_bar:
        if self.enabled:
            from tqdm import tqdm

            self.bar = tqdm(
                total=self.trainer.config.total_steps,
                initial=self.trainer.step,
                unit="step",
                dynamic_ncols=True,
                mininterval=2.0,
            )
            self.trainer.on_progress = self._update
        return self

    def _update(self, progress) -> None:
        self.bar.update(progress.step - self.bar.n)
        postfix = {"steps/s": f"{progress.steps_per_s:.0f}"}
        if progress.success_rate is not None:
            postfix["success"] = f"{progress.success_rate:.2f}"
        elif progress.mean_return is not None:
            postfix["return"] = f"{progress.mean_return:.1f}"
        if progress.weights:
            postfix.update({name: f"{w:.2f}" for name, w in progress.weights.items()})
        self.bar.set_postfix(postfix, refresh=False)

    def __exit__(self, *exc) -> None:
        if self.bar is not None:
            self.bar.close()
