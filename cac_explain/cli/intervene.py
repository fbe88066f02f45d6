"""`cac-explain intervene RUN --step S`: the interventional check of a checkpoint's weights."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from cac_explain.explain.intervention import InterventionResult


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "intervene",
        help="perturb one action dimension at a time and compare the effects with the weights",
        description="Run the policy saved at STEP unperturbed and with one action dimension at a "
        "time perturbed at the policy's own scale (its std for that dimension), over the same "
        "evaluation seeds, and print per dimension the causal weight of that stage, the change "
        "in return and in reward per step with bootstrap intervals, and the Spearman rank "
        "correlation between the weights and |change in return| (docs/intervention.md).",
    )
    parser.add_argument("run", metavar="RUN", help="run directory")
    parser.add_argument("--step", type=int, required=True, help="a checkpoint step of the run")
    parser.add_argument(
        "--episodes", type=int, default=10, help="episodes per variant (default 10)"
    )
    parser.add_argument(
        "--noise-scale",
        type=float,
        default=1.0,
        help="multiple of the policy's own std (default 1; 0 perturbs nothing)",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the noise and the bootstrap")
    parser.add_argument("--max-steps", type=int, help="cut episodes short (default: the task's)")
    parser.add_argument("--json", action="store_true", help="print the result as one JSON object")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    import json
    import sys

    from cac_explain.explain.intervention import intervention_check
    from cac_explain.rendering import RenderingError
    from cac_explain.runs import RunStoreError
    from cac_explain.runs.errors import NoCheckpointError

    try:
        result = intervention_check(
            args.run,
            args.step,
            episodes=args.episodes,
            noise_scale=args.noise_scale,
            seed=args.seed,
            max_episode_steps=args.max_steps,
        )
    except NoCheckpointError as error:
        steps = ", ".join(str(s) for s in error.available) or "none"
        print(f"cac-explain intervene: no checkpoint at step {error.step} in {error.run_path}; "
              f"checkpoints: {steps}", file=sys.stderr)  # fmt: skip
        return 2
    except (RenderingError, RunStoreError, FileNotFoundError, ValueError) as error:
        print(f"cac-explain intervene: {error}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(result.to_record()))
    else:
        print(format_table(result))
    return 0


def format_table(result: InterventionResult) -> str:
    """The per-dimension table and the rank correlation, as the CLI prints them."""
    settings = result.settings
    confidence = round(100 * settings.confidence)
    applied = {True: "applied", False: "recorded, not applied", None: "none"}
    lines = [
        f"{result.task_id}  checkpoint {result.step}  weights of the timeline record at "
        f"{result.timeline_step} ({applied[result.weights_applied]})",
        f"{settings.episodes} episodes x {settings.max_episode_steps} steps, noise scale "
        f"{settings.noise_scale} ({settings.perturbation}), seed {settings.seed}; "
        f"baseline return {_mean(result.baseline_returns):.2f}",
        "",
        f"{'dimension':<18} {'weight':>7}  {'d return':>9} {f'{confidence}% CI':>21}  "
        f"{'d reward/step':>13} {f'{confidence}% CI':>21}  {'|d action|':>10}",
    ]
    weights = result.weights
    for d, name in enumerate(result.action_names):
        weight = "-" if weights is None else f"{weights[d]:.3f}"
        lo, hi = result.return_ci[d]
        rlo, rhi = result.reward_ci[d]
        lines.append(
            f"{name:<18} {weight:>7}  {result.return_effects[d]:>9.2f} "
            f"{f'[{lo:.2f}, {hi:.2f}]':>21}  {result.reward_effects[d]:>13.4f} "
            f"{f'[{rlo:.4f}, {rhi:.4f}]':>21}  {result.action_shift[d]:>10.4f}"
        )
    rho, p = result.spearman_rho, result.spearman_p
    label = "Spearman rho (weights vs |d return|)"
    lines.append("")
    if rho is None:
        lines.append(f"{label}: undefined (constant weights or effects)")
    else:
        test = "exact permutation" if len(result.action_names) <= 8 else "t approximation"
        lines.append(f"{label}: {rho:.3f}, p = {p:.3f} ({test})")
    lines.append(f"({result.seconds:.1f} s)")
    return "\n".join(lines)


def _mean(values: list[float]) -> float:
    return sum(values) / len(values)
