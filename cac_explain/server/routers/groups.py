"""Runs of one task and variant over seeds, as a group (`cac_explain.explain.groups`)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated, Literal

from fastapi import APIRouter, HTTPException, Path, Query
from fastapi.responses import Response

from cac_explain.export.formats import MEDIA_TYPES
from cac_explain.server.deps import Registry
from cac_explain.server.http import (
    NOT_FOUND_OR_CONFLICT,
    attachment,
    export_errors,
)
from cac_explain.server.models import Band, ErrorMessage, GroupSummary, GroupView
from cac_explain.server.registry import RunRegistry, ServedRun

if TYPE_CHECKING:
    from cac_explain.explain.groups import GroupMembers, SeedSeries

router = APIRouter(prefix="/api/groups", tags=["groups"])


def summarize(
    members: GroupMembers, runs: list[ServedRun]
) -> tuple[GroupSummary, list[SeedSeries]]:
    """A group's summary and its runs' `SeedSeries` (the series as the runs are now)."""
    from cac_explain.explain.groups import median_seed

    series = [entry.seed_series() for entry in runs]
    summary = GroupSummary(
        id=members.id,
        task_id=members.task_id,
        variant=members.variant,
        run_ids=[entry.id for entry in runs],
        seeds=[entry.run.seed for entry in runs],
        median_run_id=median_seed(series).run_id,
    )
    return summary, series


GroupId = Annotated[str, Path(pattern=r"^[0-9a-f]{12}$", description="an id from /api/groups")]


def _members(registry: RunRegistry, group_id: str) -> tuple[GroupMembers, list[ServedRun]]:
    """Every task and variant with two runs or more is a group (`registry.groups()`); this
    one's membership and its runs ordered by seed, or a 404."""
    match = next(((m, runs) for m, runs in registry.groups() if m.id == group_id), None)
    if match is None:
        raise HTTPException(404, f"no group {group_id!r} on this server; see /api/groups")
    return match


@router.get("", response_model=list[GroupSummary], summary="runs grouped over seeds")
def list_groups(registry: Registry) -> list[GroupSummary]:
    return [summarize(members, runs)[0] for members, runs in registry.groups()]


@router.get(
    "/{group_id}",
    response_model=GroupView,
    responses={404: {"model": ErrorMessage}},
    summary="a group's mean weights with bands, each seed's weights, stages across seeds",
)
def get_group(registry: Registry, group_id: GroupId) -> GroupView:
    from cac_explain.explain.groups import (
        TRAINING_SUCCESS,
        group_posthoc,
        group_progress,
        group_stages,
        group_timeline,
    )
    from cac_explain.explain.posthoc import PROTOCOLS
    from cac_explain.explain.stage_checks import aggregate, stage_pairs

    members, runs = _members(registry, group_id)
    summary, series = summarize(members, runs)
    names = runs[0].run.action_names
    timeline = group_timeline(series)

    def columns(matrix) -> dict[str, list[float]]:
        return {name: matrix[:, i].tolist() for i, name in enumerate(names)}

    stages = group_stages(series, names, timeline=timeline)
    wanted, done = stage_pairs([entry.stage_check_run() for entry in runs], stages)
    progress = {}
    metrics = ("success_rate", TRAINING_SUCCESS, "mean_return")
    bands = [(metric, group_progress(series, metric)) for metric in metrics]
    bands += [(f"posthoc_{p.replace('-', '_')}", group_posthoc(series, p)) for p in PROTOCOLS]
    for name, (steps, mean, low, high) in bands:
        if len(steps):
            progress[name] = Band(
                steps=steps.tolist(), mean=mean.tolist(), low=low.tolist(), high=high.tolist()
            )
    return GroupView(
        group=summary,
        steps=timeline.steps.tolist(),
        action_names=names,
        level=timeline.level,
        interval=timeline.interval,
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


# A sync def: FastAPI runs it in its threadpool, so drawing the figure never blocks the event loop.
@router.get(
    "/{group_id}/export.{fmt}",
    response_class=Response,
    responses=NOT_FOUND_OR_CONFLICT,
    summary="the group as a paper figure (pdf, svg, png), a table (csv, json, parquet) or its "
    "stages in words (txt): what `cac-explain export RUN --what group` writes, over the runs "
    "this server serves",
)
def download_group(
    registry: Registry,
    group_id: GroupId,
    fmt: Annotated[str, Path(description="pdf, svg, png, csv, json, parquet or txt")],
    size: Annotated[Literal["single", "double"], Query(description="figure width")] = "single",
) -> Response:
    from cac_explain.export.formats import FORMATS
    from cac_explain.export.group import export_group, seed_group_of
    from cac_explain.runs import open_run

    if fmt not in FORMATS["group"]:
        raise HTTPException(404, f"a group exports as {', '.join(FORMATS['group'])}; not {fmt!r}")
    members, runs = _members(registry, group_id)
    # The exporter reads runs of its own: the registry's are refreshed by its poller.
    with export_errors():
        data = export_group(seed_group_of([open_run(entry.path) for entry in runs]), fmt, size=size)
    wide = "-double" if size == "double" and fmt in ("pdf", "svg", "png") else ""
    name = f"{members.task_id.replace('/', '-')}-{members.variant}-seeds{wide}.{fmt}"
    return Response(
        data,
        media_type=MEDIA_TYPES[fmt],
        headers={"Content-Disposition": attachment(name), "Cache-Control": "no-cache"},
    )
