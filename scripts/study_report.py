"""The hammer study's numbers as markdown, for docs/study.md and the README.

Per algorithm and seed: the evaluations that succeeded, the final evaluation success and return
(the last 10 % of the budget, as `cac-explain compare` scores them), the training episodes that
succeeded over the run and in that window, the post hoc evaluations there (`cac-explain
evaluate`: the stochastic policy, and the deterministic one on held-out configurations), the
training-episode success per 50k-step window, the mean causal weights per window, each seed's
stages, each seed beside ACE's hammer figure, and the group's stages "in k of n seeds". Counts,
not intervals: one run's episodes share its policy's history, so a binomial interval over them
would say nothing about the algorithm. Whether the weights lead the success is not asked of one
run (docs/study.md, "What is not asked").
Usage: python scripts/study_report.py [STUDY_DIR] (default checkpoints/hammer-study)
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd

from cac_explain.compare.comparison import FINAL_WINDOW
from cac_explain.explain.groups import group_stages, seed_series
from cac_explain.explain.stages import detect_stages, format_step, weight_matrix
from cac_explain.runs import Run, open_run

WINDOW_STEPS = 50_000
NOT_YET = "–"  # a window the run has not reached
LATE_STEP = 250_000  # "the later stages": after ACE's first stage mark
WEIGHT_WINDOWS = ((0, 100_000), (100_000, 250_000), (250_000, 400_000), (400_000, 500_000))


def _counted(episodes: pd.DataFrame) -> tuple[int, int]:
    return int(episodes["successes"].sum()), int(episodes["episodes"].sum())


def seed_row(run: Run) -> dict[str, str]:
    budget = run.total_steps
    metrics, episodes = run.metrics, run.training_episodes()
    final = metrics[metrics["step"] > budget * (1 - FINAL_WINDOW)]
    succeeded = metrics.loc[metrics["success_rate"] > 0, "step"]
    k, n = _counted(episodes)
    k_last, n_last = _counted(episodes[episodes["step"] > budget * (1 - FINAL_WINDOW)])
    last = f"{k_last} of {n_last} ({k_last / n_last:.1%})" if n_last else NOT_YET
    return {
        "seed": str(run.seed),
        "evaluations that succeeded": f"{len(succeeded)} of {len(metrics)}"
        + (f" ({', '.join(format_step(int(s)) for s in succeeded)})" if len(succeeded) else ""),
        "final one-episode evaluation success": f"{final['success_rate'].mean():.2f}"
        if len(final)
        else NOT_YET,
        "final return": f"{final['mean_return'].mean():.0f}" if len(final) else NOT_YET,
        "training episodes that succeeded": f"{k:,} of {n:,} ({k / n:.1%})" if n else NOT_YET,
        "last 10 %": last,
        **{
            f"{protocol}, last 10 %": posthoc_cell(run, protocol, budget)
            for protocol in ("stochastic", "held-out")
        },
    }


def posthoc_cell(run: Run, protocol: str, budget: int) -> str:
    """The post hoc episodes of ``protocol`` (`cac-explain evaluate`) at the checkpoints of the
    final window that succeeded, as k of n."""
    counts = run.posthoc_checkpoints
    window = counts[
        (counts["protocol"] == protocol) & (counts["step"] > budget * (1 - FINAL_WINDOW))
    ]
    if window.empty:
        return NOT_YET
    k, n = int(window["successes"].sum()), int(window["episodes"].sum())
    return f"{k} of {n} ({k / n:.0%})"


def _trained_to(run: Run) -> int:
    records = run.records("train")
    return int(records[-1]["step"]) if records else 0


def still_training(runs: list[Run]) -> str | None:
    """The sentence naming the runs short of their budget (a study read while it trains)."""
    reached = {run.seed: _trained_to(run) for run in runs}
    short = [run for run in runs if reached[run.seed] < run.total_steps]
    if not short:
        return None
    named = ", ".join(
        f"seed {run.seed} ({format_step(reached[run.seed])} of {format_step(run.total_steps)} "
        "steps)"
        for run in short
    )
    return f"Still training: {named}; its cells for steps not reached yet read {NOT_YET}."


def windows_row(run: Run) -> list[str]:
    episodes = run.training_episodes()
    cells = []
    for start in range(0, run.total_steps, WINDOW_STEPS):
        inside = episodes[(episodes["step"] > start) & (episodes["step"] <= start + WINDOW_STEPS)]
        k, n = _counted(inside)
        cells.append(f"{k / n:.2f}" if n else NOT_YET)
    return cells


def weights_rows(run: Run) -> list[list[str]]:
    steps, weights = weight_matrix(run)
    rows = []
    for start, end in WEIGHT_WINDOWS:
        inside = (steps > start) & (steps <= end)
        window = f"{format_step(start)}-{format_step(end)}"
        if not inside.any():
            rows.append([window, *(NOT_YET for _ in run.action_names)])
            continue
        rows.append([window, *(f"{m:.2f}" for m in weights[inside].mean(axis=0))])
    return rows


def ace_marks_row(run: Run) -> list[str]:
    """One seed against ACE's hammer figure (`causal.gif` in the ACE repository: the first stage
    change near 0.25M, the gripper's weight near 1.7-1.8 by 0.5M, x, y, z down to 0.6-0.8): its
    first stage change, the gripper's highest weight, the end-effector's lowest, and the
    dimension with the highest weight in most intervals after LATE_STEP (a tie: the first)."""
    steps, weights = weight_matrix(run)
    stages = detect_stages(run)
    gripper = [i for i, name in enumerate(run.action_names) if "gripper" in name]
    others = [i for i in range(len(run.action_names)) if i not in gripper]
    late = weights[steps > LATE_STEP]
    leads = np.bincount(late.argmax(axis=1), minlength=len(run.action_names)) if len(late) else []
    leader = int(np.argmax(leads)) if len(late) else None
    return [
        str(run.seed),
        format_step(stages[1].start_step) if len(stages) > 1 else "none",
        f"{weights[:, gripper].max():.2f}" if gripper and len(weights) else NOT_YET,
        f"{weights[:, others].min():.2f}" if others and len(weights) else NOT_YET,
        NOT_YET
        if leader is None
        else f"{run.action_names[leader]} ({leads[leader]} of {len(late)})",
    ]


def table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join("---" for _ in header) + " |"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def report(study: Path) -> str:
    parts = []
    for algo in ("cac", "sac"):
        runs = [open_run(path) for path in sorted(study.glob(f"*-{algo}-s*"))]
        if not runs:
            continue
        parts.append(f"## {algo.upper()}: {len(runs)} seed{'s' if len(runs) > 1 else ''}")
        unfinished = still_training(runs)
        if unfinished:
            parts.append(unfinished)
        rows = [seed_row(run) for run in runs]
        parts.append(table(list(rows[0]), [list(row.values()) for row in rows]))
        starts = range(0, runs[0].total_steps, WINDOW_STEPS)
        header = ["seed", *(f"{format_step(s)}-{format_step(s + WINDOW_STEPS)}" for s in starts)]
        parts.append("Training-episode success per window:\n\n" + table(
            header, [[str(run.seed), *windows_row(run)] for run in runs]
        ))  # fmt: skip
        for run in runs:
            parts.append(
                f"Seed {run.seed}: mean weights per window\n\n"
                + table(["steps", *run.action_names], weights_rows(run))
            )
            parts.append(
                "\n".join(f"{i}. {stage.sentence}" for i, stage in enumerate(detect_stages(run), 1))
            )
        parts.append(
            "Beside ACE's hammer figure (first change near 0.25M; gripper near 1.7-1.8 by 0.5M; "
            "x, y, z down to 0.6-0.8):\n\n"
            + table(
                [
                    "seed",
                    "first stage change",
                    "gripper's highest weight",
                    "end-effector's lowest weight",
                    f"highest in most intervals after {format_step(LATE_STEP)}",
                ],
                [ace_marks_row(run) for run in runs],
            )
        )
        stages = group_stages([seed_series(run) for run in runs], runs[0].action_names)
        parts.append(
            "Group stages:\n\n" + "\n".join(f"{i}. {s.sentence}" for i, s in enumerate(stages, 1))
        )
    return "\n\n".join(parts) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("study", type=Path, nargs="?", default=Path("checkpoints/hammer-study"))
    args = parser.parse_args()
    print(report(args.study), end="")


if __name__ == "__main__":
    main()
