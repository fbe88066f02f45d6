"""Copy a (possibly still training) run into a compact, shippable run directory.

Keeps run.json and every complete record, and `--checkpoints` policy checkpoints spread evenly
over training (the first and the newest always), cast to `--dtype`, and the stored checks
(`checks/`, as `cac-explain stage-checks` writes them). Resume states (optimisers, replay buffer)
are left behind: a shipped run is for reading and explaining, not for resuming. With `--command`
(the exact command that trained it) a README.md is written: the command, the settings, the
machine and wall time (from run.json and the training records), the evaluations, the post hoc
evaluations where the run has them (`cac-explain evaluate`), and what is shipped; `--provenance`
adds a line on where the run came from (the commit it trained from, whether it was continued or
retrained). `--refresh-readme DEST_DIR` writes a shipped run's README again from what it holds
now (after `cac-explain evaluate` ran on it), keeping its command and provenance lines.
Usage: python scripts/ship_run.py SOURCE_RUN DEST_DIR [--checkpoints 25] [--dtype float16]
       [--command "cac-explain sweep ..."] [--provenance "..."]
       python scripts/ship_run.py --refresh-readme DEST_DIR
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from cac_explain.runs import STREAMS, Run, open_run
from cac_explain.runs.checkpoints import load_tensors, save_tensors
from cac_explain.runs.layout import CHECKS_DIR, RUN_FILE, policy_path, stream_path


def spread(steps: list[int], count: int) -> list[int]:
    """`count` of `steps` spread evenly over their range, first and last included."""
    if len(steps) <= count:
        return steps
    wanted = np.linspace(steps[0], steps[-1], count)
    return sorted({min(steps, key=lambda s, w=w: abs(s - w)) for w in wanted})


def describe(
    run: Run, command: str, dtype: str, n_checkpoints: int, provenance: str | None = None
) -> str:
    """The shipped run's README: what was trained, how, where, how long, how it did."""
    config = run.config
    agent = config.get("agent") or {}
    train = run.records("train")
    evaluations = run.records("eval")
    last_step = run.checkpoints[-1][0]
    machine = (json.loads((run.path / RUN_FILE).read_text()).get("machine")) or {}
    wall = max((r.get("wall_seconds") or 0.0 for r in train), default=0.0)
    rates = [r["steps_per_s"] for r in train if r.get("updates")]
    success = [r.get("success_rate") for r in evaluations]
    returns = [r.get("mean_return") for r in evaluations]
    final = evaluations[-1] if evaluations else {}
    best = max(
        (r for r in evaluations if r.get("success_rate") is not None),
        key=lambda r: r["success_rate"],
        default=None,
    )
    hidden = " x ".join(str(h) for h in agent.get("hidden_sizes", []))
    lines = [
        f"# {run.path.name}",
        "",
        f"{run.algo.upper()} on `{run.task_id}`, seed {run.seed}, {last_step:,} environment "
        f"steps (of {config.get('total_steps', 0):,} planned).",
        "",
        f"- Command: `{command}`",
        *([f"- Provenance: {provenance}"] if provenance else []),
        f"- Preset `{config.get('preset')}`: networks {hidden}, batch {agent.get('batch_size')}, "
        f"N_c = {config.get('causal_samples')}, I = {config.get('causal_interval')}, "
        f"{config.get('random_steps', config.get('learning_starts'))} random steps, updates "
        f"once the replay holds more than {config.get('learning_starts')} transitions, task "
        f"variation `{config.get('task_variation', 'per-episode')}`, causal prior "
        f"`{config.get('causal_prior')}`. Every value is in `run.json`.",
        f"- Machine: {machine.get('cpu', 'not recorded')}, {machine.get('logical_cpus', '?')} "
        f"logical CPUs, {machine.get('platform', '')}; {_precision(train)}; wall time "
        f"{wall / 3600:.2f} h of "
        f"training (median {np.median(rates) if rates else float('nan'):.0f} env steps/s).",
        f"- Evaluation: every {config.get('eval_every'):,} steps, "
        f"{config.get('eval_episodes')} deterministic episodes from fixed seeds. Final success "
        f"rate {final.get('success_rate')} at {final.get('step', 0):,} steps (mean return "
        f"{final.get('mean_return', float('nan')):.1f})"
        + (
            f"; best {best['success_rate']} at {best['step']:,} steps." if best is not None else "."
        ),
        f"- Evaluations: {len(success)}; mean return over them "
        f"{np.nanmean([r for r in returns if r is not None]) if returns else float('nan'):.1f}."
        + _repeated_episodes_note(evaluations, config.get("eval_episodes")),
        *_training_episodes_line(run, last_step),
        *_posthoc_line(run),
        *_term_weights_line(run),
        f"- Shipped: `run.json`, the timeline ({len(run.records('timeline'))} intervals), "
        f"evaluations and training scalars up to {last_step:,} steps, {n_checkpoints} "
        f"policy-only checkpoints ({dtype} safetensors)"
        + (", the stored stage checks (`checks/`)" if (run.path / CHECKS_DIR).is_dir() else "")
        + ". No replay buffer, no optimiser state: it cannot be resumed.",
        "",
    ]
    return "\n".join(lines)


def _precision(train: list[dict]) -> str:
    """The matmuls' precision as the run trained, from its train records (`bf16_matmuls`)."""
    flags = [r["bf16_matmuls"] for r in train if r.get("bf16_matmuls") is not None]
    if not flags:
        return "matmul precision not recorded"
    in_bf16 = sum(1 for flag in flags if flag)
    if in_bf16 == len(flags):
        return "matmuls in bf16 autocast"
    if in_bf16 == 0:
        return "matmuls in fp32"
    return f"matmuls in bf16 autocast in {in_bf16} of {len(flags)} train records, fp32 in the rest"


def _repeated_episodes_note(evaluations: list[dict], episodes: int | None) -> str:
    """Under one fixed task configuration a deterministic policy plays the same episode at every
    seed: an evaluation's episodes are then one episode repeated, and its success rate 0 or 1.
    Said where every evaluation's returns are bitwise identical (`std_return` keeps float residue
    of identical values, so the returns themselves are compared)."""
    returns = [r.get("returns") for r in evaluations]
    if not returns or any(not isinstance(r, list) or len(set(r)) != 1 for r in returns):
        return ""
    return (
        f" In every one of them its {episodes} episodes have bitwise identical returns (task "
        "variation `fixed`, a deterministic policy): each evaluation is one episode repeated, "
        "its success rate 0 or 1, not an average over episodes."
    )


def _posthoc_line(run: Run) -> list[str]:
    """The run's post hoc evaluations (`cac-explain evaluate`), per protocol: the checkpoints
    evaluated and the episodes that succeeded at the last of them."""
    counts = run.posthoc_checkpoints
    if counts.empty:
        return []
    said = []
    labels = {"stochastic": "the stochastic policy on its own configuration",
              "held-out": "the deterministic policy on held-out configurations"}  # fmt: skip
    for protocol, label in labels.items():
        mine = counts[counts["protocol"] == protocol]
        if mine.empty:
            continue
        last = mine.iloc[-1]  # sorted by step
        at = f"{int(last['step']):,} steps"
        if np.isnan(last["successes"]):
            outcome = f"mean return {last['mean_return']:.1f} at {at}"
        else:
            outcome = f"{int(last['successes'])} of {int(last['episodes'])} succeeding at {at}"
            best = mine.loc[mine["successes"].idxmax()]
            if len(mine) > 1 and best["successes"] > 0:
                outcome += f" (most: {int(best['successes'])} at {int(best['step']):,} steps)"
        said.append(
            f"{label}: {len(mine)} checkpoints of {int(last['episodes'])} episodes, {outcome}"
        )
    heading = "- Post hoc evaluation (`cac-explain evaluate`, docs/evaluation.md): "
    return [heading + "; ".join(said) + "."]


def _term_weights_line(run: Run) -> list[str]:
    """The run's reward-term fits (training's or `cac-explain term-weights`'), and at the last
    fitted step each term's raw coefficient of every action dimension."""
    fits = run.term_weights
    if fits.empty:
        return []
    sources = " and ".join(dict.fromkeys(fits["source"]))
    steps = sorted(set(fits["step"]))
    last = fits[fits["step"] == steps[-1]]
    by_term = "; ".join(
        f"{term}: " + ", ".join(f"{r.dimension} {r.coefficient:+.3f}" for r in rows.itertuples())
        for term, rows in last.groupby("term", sort=False)
    )
    return [
        f"- Reward-term weights ({sources}, docs/causal.md): {len(steps)} fitted steps; the raw "
        f"coefficients at {steps[-1]:,} steps by term: {by_term}."
    ]


def _training_episodes_line(run: Run, last_step: int) -> list[str]:
    """How many training episodes (the exploring policy) succeeded, over the run and in the last
    tenth of its steps (the window `cac-explain compare` scores)."""
    episodes = run.training_episodes()
    if episodes.empty:
        return []
    last = episodes[episodes["step"] > 0.9 * last_step]

    def share(frame: pd.DataFrame) -> str:
        k, n = int(frame["successes"].sum()), int(frame["episodes"].sum())
        return f"{k:,} of {n:,} ({k / n:.1%})" if n else "none"

    return [
        f"- Training episodes that succeeded: {share(episodes)}; in the last 10 % of the steps "
        f"{share(last)}."
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("source", type=Path, nargs="?")
    parser.add_argument("dest", type=Path, nargs="?")
    parser.add_argument("--checkpoints", type=int, default=25)
    parser.add_argument("--dtype", choices=("float16", "float32"), default="float16")
    parser.add_argument("--command", help="the command that trained the run (for its README)")
    parser.add_argument("--provenance", help="where the run came from (for its README)")
    parser.add_argument("--refresh-readme", type=Path, metavar="DEST_DIR",
                        help="rewrite a shipped run's README from what it holds now")  # fmt: skip
    args = parser.parse_args()
    if args.refresh_readme is not None:
        refresh_readme(args.refresh_readme)
        return
    if args.source is None or args.dest is None:
        parser.error("SOURCE_RUN and DEST_DIR are required unless --refresh-readme is given")

    run = open_run(args.source, strict=True)
    if args.dest.exists():
        shutil.rmtree(args.dest)
    (args.dest / "checkpoints").mkdir(parents=True)
    shutil.copyfile(args.source / RUN_FILE, args.dest / RUN_FILE)

    # Records up to the newest checkpoint only, so the shipped run is one consistent snapshot.
    last_step = run.checkpoints[-1][0]
    for stream in STREAMS:
        with stream_path(args.dest, stream).open("w") as out:
            for record in run.records(stream):
                if record["step"] <= last_step:
                    out.write(json.dumps(record, allow_nan=False) + "\n")

    dtype = getattr(torch, args.dtype)
    kept = spread([step for step, _ in run.checkpoints], args.checkpoints)
    for step in kept:
        tensors, metadata = load_tensors(policy_path(args.source, step))
        header = {**metadata, "dtype": args.dtype}
        save_tensors(policy_path(args.dest, step), tensors, header, dtype)
    if (args.source / CHECKS_DIR).is_dir():
        shutil.copytree(args.source / CHECKS_DIR, args.dest / CHECKS_DIR)
    if args.command:
        readme = describe(
            open_run(args.dest, strict=True), args.command, args.dtype, len(kept), args.provenance
        )
        (args.dest / "README.md").write_text(readme)
    size = sum(f.stat().st_size for f in args.dest.rglob("*") if f.is_file())
    print(
        json.dumps(
            {"dest": str(args.dest), "last_step": last_step, "checkpoints": kept, "bytes": size}
        )
    )


def refresh_readme(dest: Path) -> None:
    """Write ``dest``'s README again, keeping the command and provenance it names."""
    lines = (dest / "README.md").read_text().splitlines()

    def said(prefix: str) -> str | None:
        found = [line[len(prefix) :] for line in lines if line.startswith(prefix)]
        return found[0] if found else None

    command = said("- Command: `")
    if command is None:
        raise SystemExit(f"{dest / 'README.md'} names no command to keep")
    run = open_run(dest, strict=True)
    dtypes = {load_tensors(path)[1].get("dtype") for _, path in run.checkpoints}
    readme = describe(
        run, command.rstrip("`"), "/".join(sorted(map(str, dtypes))), len(run.checkpoints),
        said("- Provenance: "),
    )  # fmt: skip
    (dest / "README.md").write_text(readme)


if __name__ == "__main__":
    main()
