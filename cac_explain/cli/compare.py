"""`cac-explain compare RUN_OR_FOLDER ...`: curves, aggregate metrics and compute time of runs."""

from __future__ import annotations

import argparse
import sys
from typing import TYPE_CHECKING

from cac_explain.cli._help import DefaultsHelpFormatter

if TYPE_CHECKING:
    from cac_explain.compare import Comparison

TABLE_FORMATS = ("csv", "json", "parquet")
FIGURE_FORMATS = ("pdf", "svg", "png")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "compare",
        help="compare runs: curves with CIs over seeds, rliable aggregates, compute time",
        description="Group runs by task and variant (the algorithm and the hyperparameters the "
        "runs of that algorithm differ in), then print and optionally export: success rate and "
        "return against steps (mean over seeds, bootstrap band), the paper's Fig. 4 aggregates "
        "over tasks (Median, IQM, Mean, Optimality Gap, stratified bootstrap CIs), the "
        "probability of improvement, and training time per task (Fig. 8).",
        formatter_class=DefaultsHelpFormatter,
    )
    parser.add_argument("sources", nargs="+", help="run directories or folders of runs")
    parser.add_argument("--metric", choices=("auto", "success_rate", "return"), default="auto",
                        help="what the aggregates score (auto: success rate where every run "
                        "has one, else the per-task normalised return)")  # fmt: skip
    parser.add_argument("--at-step", type=int,
                        help="step budget of the final scores (default: per task, the last "
                        "evaluation step all its runs reached)")  # fmt: skip
    parser.add_argument("--reps", type=int, default=2000, help="bootstrap replicates")
    parser.add_argument("--confidence", type=float, default=0.95, help="interval coverage")
    parser.add_argument("--seed", type=int, default=0, help="bootstrap seed")
    parser.add_argument("--out", help="folder to write every table and figure to")
    parser.add_argument("--tables", default="csv", help="comma-separated: csv, json, parquet")
    parser.add_argument("--figures", default="pdf,png", help="comma-separated: pdf, svg, png")
    parser.add_argument("--size", choices=("single", "double"), default="double",
                        help="figure width: one column or the full text width")  # fmt: skip
    parser.add_argument("--json", action="store_true", help="print the comparison as JSON")
    parser.set_defaults(handler=run)


def _formats(text: str, allowed: tuple[str, ...], what: str) -> tuple[str, ...]:
    formats = tuple(f.strip().lower() for f in text.split(",") if f.strip())
    unknown = [f for f in formats if f not in allowed]
    if unknown:
        raise ValueError(f"{what} formats are {', '.join(allowed)}; not {', '.join(unknown)}")
    return formats


def run(args: argparse.Namespace) -> int:
    import json

    from cac_explain.compare import ComparisonError, compare_runs

    try:
        tables = _formats(args.tables, TABLE_FORMATS, "table")
        figures = _formats(args.figures, FIGURE_FORMATS, "figure")
        comparison = compare_runs(
            args.sources,
            metric=args.metric,
            at_step=args.at_step,
            reps=args.reps,
            confidence=args.confidence,
            seed=args.seed,
        )
    except (ComparisonError, ValueError) as error:
        print(f"cac-explain compare: {error}", file=sys.stderr)
        return 2
    for warning in comparison.warnings:
        print(f"warning: {warning}", file=sys.stderr)
    if args.json:
        print(json.dumps(comparison.to_record(), indent=1))
    else:
        print(summary(comparison))
    if args.out:
        from cac_explain.export.comparison_figures import export_comparison

        written = export_comparison(
            comparison, args.out, table_formats=tables, figure_formats=figures, size=args.size
        )
        print(f"wrote {len(written)} files to {args.out}", file=sys.stderr if args.json else None)
    return 0


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"


def summary(comparison: Comparison) -> str:
    """The comparison as plain-text tables: each seed's score first, then what the seeds say
    together (means, intervals named for what they are, P(X > Y), the seeds a difference needs)."""
    import pandas as pd

    from cac_explain.compare import AGGREGATES
    from cac_explain.explain.stages import format_step

    budgets = sorted(set(comparison.budget_steps.values()))
    budget = " / ".join(format_step(step) for step in budgets)
    metric = "success rate" if comparison.score_metric == "success_rate" else "normalised return"
    runs = comparison.runs
    window = (
        f"score: the training-time evaluations' {metric} (the deterministic policy; under a "
        f"fixed task configuration each is one episode repeated), mean over the last 10% of "
        f"each task's budget, {budget} steps"
    )
    signals = {
        "final_training_success": "the training episodes that succeeded there",
        "final_stochastic_success": "the stochastic policy's post hoc episodes (cac-explain "
        "evaluate) at the checkpoints there",
        "final_held_out_success": "the deterministic policy's on held-out configurations",
    }
    per_seed = runs.set_index(["task_id", "variant", "seed"])[
        ["score", "final_return", *signals]
    ].sort_index()
    for column, meaning in signals.items():
        if per_seed[column].isna().all():
            per_seed = per_seed.drop(columns=column)
        else:
            window += f"; {column}: {meaning}"
    per_group = runs.groupby(["task_id", "variant"]).agg(
        seeds=("seed", "size"), mean=("score", "mean"), min=("score", "min"), max=("score", "max")
    )
    cells = comparison.aggregates.assign(
        cell=[
            f"{row.estimate:.3f} [{row.low:.3f}, {row.high:.3f}]"
            for row in comparison.aggregates.itertuples()
        ]
    )
    aggregates = cells.pivot(index="variant", columns="metric", values="cell")
    aggregates = aggregates[[m for m in AGGREGATES if m in aggregates.columns]]
    intervals = ", ".join(sorted(comparison.aggregates["interval"].unique()))
    time = comparison.compute_time.set_index(["task_id", "variant"])[
        ["n_runs", "steps", "wall_hours", "causal_hours", "wall_hours_per_1m_steps"]
    ]
    with pd.option_context("display.width", 160, "display.max_columns", 20, "display.precision", 3):
        parts = [
            f"{_count(len(runs), 'run')}, {_count(len(comparison.tasks), 'task')}, variants: "
            + ", ".join(comparison.variants),
            f"\nfinal scores of each seed ({window}):",
            per_seed.to_string(),
            "\nover seeds (min and max: the seeds' range):",
            per_group.to_string(),
            f"\naggregates over tasks (rliable; intervals: {intervals or 'none'}):",
            aggregates.to_string() if not aggregates.empty else "(none: no task every variant ran)",
        ]
        if not comparison.improvement.empty:
            parts += ["\nprobability of improvement P(X > Y):"]
            parts += [
                f"  P({row.variant_x} > {row.variant_y}) = {row.probability:.3f} "
                f"[{row.low:.3f}, {row.high:.3f}] ({row.interval}; {row.n_x} and {row.n_y} seeds)"
                for row in comparison.improvement.itertuples()
            ]
        if not comparison.seeds_needed.empty:
            parts += [
                "\nseeds needed (two-sided t-test, alpha 0.05, 80% power; Colas et al. 2018):"
            ]
            parts += [seeds_needed_line(row) for row in comparison.seeds_needed.to_dict("records")]
        parts += ["\ntraining time:", time.to_string()]
    return "\n".join(parts)


def seeds_needed_line(row: dict) -> str:
    """One pair's power analysis in words."""
    from cac_explain.compare.comparison import seeds_column
    from cac_explain.compare.seed_statistics import DIFFERENCES

    pair = f"  {row['task_id']}, {row['variant_x']} vs {row['variant_y']}"
    if row["detectable_difference"] is None:
        return f"{pair}: the seeds' scores have no spread to estimate power from"
    needed = ", ".join(
        f"{d:g}: {'more than 100000' if row[seeds_column(d)] is None else row[seeds_column(d)]}"
        for d in DIFFERENCES
    )
    return (
        f"{pair} ({row['n_x']} and {row['n_y']} seeds, pooled sd {row['pooled_sd']:.3f}): "
        f"these seeds detect a difference of {row['detectable_difference']:.2f} or more; "
        f"seeds per variant for a difference of {needed}"
    )
