"""`cac-explain stage-checks RUNS...`: the interventional check at every stage, over seeds."""

from __future__ import annotations

import argparse
from typing import Any


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "stage-checks",
        help="run the interventional check of every seed at the start of every group stage, "
        "store the checks in the runs and print their aggregate",
        description="Group the runs by task and variant (one run per seed), detect the stages of "
        "each group's mean timeline, run the interventional check (10 episodes, noise scale 1, "
        "seed 0: the dashboard's) of every seed's checkpoint at the start of every stage, store "
        "each check in its run (RUN/checks/; checks stored already are not run again) and print "
        "per group the mean Spearman rho between the weights and |effect on return| with a "
        "bootstrap interval over the (seed, stage) pairs and one with whole seeds resampled "
        "(docs/intervention.md).",
    )
    parser.add_argument("paths", nargs="+", metavar="RUN_OR_FOLDER", help="runs, or folders")
    parser.add_argument(
        "--max-steps", type=int, help="cut episodes short (quick looks; stored apart)"
    )
    parser.add_argument("--json", action="store_true", help="print the groups as one JSON list")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    import json
    import sys

    from cac_explain.runs import RunStoreError

    try:
        groups = _groups(args.paths)
    except (RunStoreError, FileNotFoundError, ValueError) as error:
        print(f"cac-explain stage-checks: {error}", file=sys.stderr)
        return 2
    results = []
    for task_id, variant, runs in groups:
        result = _check(task_id, variant, runs, args.max_steps, quiet=args.json)
        results.append(result)
        if not args.json:
            print(format_group(result))
    if args.json:
        print(json.dumps(results))
    return 0


def _groups(paths: list[str]) -> list[tuple[str, str, list[tuple[str, Any]]]]:
    from cac_explain.explain.groups import group_members
    from cac_explain.runs import open_runs

    runs = open_runs(paths)
    ids = [run.path.name for run in runs]
    return [
        (group.task_id, group.variant, [(ids[i], runs[i]) for i in group.members])
        for group in group_members(runs, ids)
    ]


def _check(
    task_id: str, variant: str, runs: list[tuple[str, Any]], max_steps: int | None, quiet: bool
) -> dict[str, Any]:
    import sys

    from cac_explain.explain.groups import group_stages, seed_series
    from cac_explain.explain.stage_checks import StageCheckRun, check_group

    series = [seed_series(run, run_id) for run_id, run in runs if len(run.timeline)]
    if not series:
        return {"task_id": task_id, "variant": variant, "stages": [], "aggregate": None}
    with_timeline = [(run_id, run) for run_id, run in runs if len(run.timeline)]
    stages = group_stages(series, with_timeline[0][1].action_names)

    def progress(done: int, total: int, what: str) -> None:
        if not quiet:
            print(f"  [{done + 1}/{total}] checking {what}", file=sys.stderr, flush=True)

    checked = [StageCheckRun.of(run, run_id) for run_id, run in with_timeline]
    aggregate = check_group(checked, stages, max_episode_steps=max_steps, progress=progress)
    return {
        "task_id": task_id,
        "variant": variant,
        "runs": [run_id for run_id, _ in with_timeline],
        "stages": [stage.to_record() for stage in stages],
        "aggregate": aggregate.to_record(),
    }


def format_group(result: dict[str, Any]) -> str:
    """A group's stages, its (seed, stage) pairs and the aggregate, as the CLI prints them."""
    lines = [f"{result['task_id']}  {result['variant']}  ({len(result.get('runs', []))} runs)"]
    aggregate = result["aggregate"]
    if aggregate is None:
        return lines[0] + "\n  no timeline: nothing to check"
    for index, stage in enumerate(result["stages"]):
        lines.append(f"  stage {index}: {stage['sentence']}")
    lines.append(f"  {'run':<28} {'stage':>5} {'checkpoint':>11} {'rho':>7} {'p':>7}")
    for pair in aggregate["pairs"]:
        rho = "-" if pair["rho"] is None else f"{pair['rho']:+.2f}"
        p = "-" if pair["p_value"] is None else f"{pair['p_value']:.3f}"
        lines.append(
            f"  {pair['run_id']:<28} {pair['stage']:>5} {pair['checkpoint']:>11} {rho:>7} {p:>7}"
        )
    lines.append(f"  {aggregate['sentence']}")
    return "\n".join(lines)
