"""Runs of one task and variant over seeds, as a group (`cac_explain.explain.groups`)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated

from fastapi import APIRouter, HTTPException, Path

from cac_explain.server.deps import Registry
from cac_explain.server.models import Band, ErrorMessage, GroupSummary, GroupView
from cac_explain.server.registry import RunRegistry, ServedRun

if TYPE_CHECKING:
    from cac_explain.explain.groups import SeedSeries

router = APIRouter(prefix="/api/groups", tags=["groups"])


def groups(registry: RunRegistry) -> list[tuple[GroupSummary, list[ServedRun], list[SeedSeries]]]:
    """Every task and variant with two runs or more: its summary, its runs ordered by seed and
    their `SeedSeries` (membership from `registry.groups()`, the series as the runs are now)."""
    from cac_explain.explain.groups import median_seed

    found = []
    for members, runs in registry.groups():
        series = [entry.seed_series() for entry in runs]
        summary = GroupSummary(
            id=members.id,
            task_id=members.task_id,
            variant=members.variant,
            run_ids=[entry.id for entry in runs],
            seeds=[entry.run.seed for entry in runs],
            median_run_id=median_seed(series).run_id,
        )
        found.append((summary, runs, series))
    return found


@router.get("", response_model=list[GroupSummary], summary="runs grouped over seeds")
def list_groups(registry: Registry) -> list[GroupSummary]:
    return [summary for summary, _, _ in groups(registry)]


@router.get(
    "/{group_id}",
    response_model=GroupView,
    responses={404: {"model": ErrorMessage}},
    summary="a group's mean weights with bands, each seed's weights, stages across seeds",
)
def get_group(
    registry: Registry,
    group_id: Annotated[str, Path(pattern=r"^[0-9a-f]{12}$", description="an id from /api/groups")],
) -> GroupView:
    from cac_explain.explain.groups import (
        TRAINING_SUCCESS,
        group_progress,
        group_stages,
        group_timeline,
    )
    from cac_explain.explain.stage_checks import aggregate, stage_pairs

    match = next((found for found in groups(registry) if found[0].id == group_id), None)
    if match is None:
        raise HTTPException(404, f"no group {group_id!r} on this server; see /api/groups")
    summary, runs, series = match
    names = runs[0].run.action_names
    timeline = group_timeline(series)

    def columns(matrix) -> dict[str, list[float]]:
        return {name: matrix[:, i].tolist() for i, name in enumerate(names)}

    stages = group_stages(series, names, timeline=timeline)
    wanted, done = stage_pairs([entry.stage_check_run() for entry in runs], stages)
    progress = {}
    for metric in ("success_rate", TRAINING_SUCCESS, "mean_return"):
        steps, mean, low, high = group_progress(series, metric)
        if len(steps):
            progress[metric] = Band(
                steps=steps.tolist(), mean=mean.tolist(), low=low.tolist(), high=high.tolist()
            )
    return GroupView(
        group=summary,
        steps=timeline.steps.tolist(),
        action_names=names,
        level=timeline.level,
        mean=columns(timeline.mean),
        low=columns(timeline.low),
        high=columns(timeline.high),
        per_seed={
            entry.id: columns(weights)
            for entry, weights in zip(runs, timeline.per_seed, strict=True)
        },
        stages=stages,
        progress=progress,
        checks=aggregate(done, len(wanted)),
    )
