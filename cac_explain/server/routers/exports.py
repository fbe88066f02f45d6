"""Downloads for the page's Export menu: the files ``cac_explain.export`` writes for the CLI.

Exports that show rollouts (a rollout's video or recording, the stages' filmstrip) only encode
frames already rendered: rendering an episode takes far longer than a download should wait, so
they answer 409 until the scene panel's background job has rendered the checkpoints they need.
"""

from __future__ import annotations

from contextlib import nullcontext
from typing import Annotated, Literal
from urllib.parse import quote

from fastapi import APIRouter, HTTPException, Path, Query, Response

from cac_explain.export import default_out, export
from cac_explain.export.formats import (
    EXPORTS,
    FORMATS,
    MEDIA_TYPES,
    RUN_ONLY_WHATS,
    Export,
    export_row,
    menu_rows,
)
from cac_explain.export.video import FRAME_SIZES
from cac_explain.server.deps import MAX_STEP, Entry, Scenes
from cac_explain.server.http import (
    NOT_FOUND_OR_CONFLICT,
    attachment,
    checkpoint_step,
    export_errors,
    rendering_errors,
)
from cac_explain.server.models import ErrorMessage, ExportOption
from cac_explain.server.registry import ServedRun
from cac_explain.server.scene_service import RenderingUnavailable, SceneService

router = APIRouter(prefix="/api/runs/{run_id}/exports", tags=["exports"])

ERRORS = NOT_FOUND_OR_CONFLICT
FrameSize = Literal["single", "double"]


def _downloadable(row: Export) -> bool:
    return row.what not in RUN_ONLY_WHATS and not row.file_format.folder


@router.get(
    "",
    response_model=list[ExportOption],
    responses={404: {"model": ErrorMessage}},
    summary="every (what, format) the run can be exported as: the Export menu's entries first, "
    "in its order",
)
def list_exports(entry: Entry) -> list[ExportOption]:
    listed = menu_rows()
    rows = listed + [row for row in EXPORTS if row not in listed]
    return [
        ExportOption(
            what=row.what,
            format=row.format,
            media_type=MEDIA_TYPES[row.format],
            filename=default_out(entry.run, row.what, row.format).name,
            url=f"/api/runs/{quote(entry.id)}/exports/{row.what}.{row.format}",
            needs_rendering=row.needs_rendering,
            menu=row.menu,
            label=row.label,
            sizes=list(row.sizes),
        )
        for row in rows
        if _downloadable(row)
    ]


def _rollout_checkpoints(entry: ServedRun, what: str, step: int | None) -> list[int]:
    """The checkpoints whose frames the export encodes, as the exporter will pick them."""
    snapshot = entry.snapshot
    if not snapshot.checkpoint_steps:
        raise HTTPException(404, f"run {entry.id!r} has no policy checkpoint yet to roll out")
    if what == "rollout":
        return [snapshot.checkpoint_steps[-1] if step is None else checkpoint_step(entry, step)]
    if not snapshot.stages:
        raise HTTPException(404, f"run {entry.id!r} has no stages to show: {snapshot.stage_reason}")
    # The exporter detects the stages again; only a run that grew since this snapshot can give it
    # a stage whose checkpoint is not checked here (it would then render that one itself).
    # As the filmstrip takes them (`Run.checkpoint_for`): a stage that ends before the first
    # checkpoint is shown with the first.
    first = snapshot.checkpoint_steps[0]
    return sorted({snapshot.checkpoint_for(stage.end_step) or first for stage in snapshot.stages})


def _require_rendered(
    service: SceneService,
    entry: ServedRun,
    checkpoints: list[int],
    what: str,
    fmt: str,
    size: FrameSize,
) -> None:
    width, height = FRAME_SIZES[size]
    try:
        with service.cache(entry.path) as cache, rendering_errors():
            missing = [s for s in checkpoints if not cache.status(s, width, height)["rendered"]]
    except RenderingUnavailable as error:
        raise HTTPException(409, str(error)) from error
    if not missing:
        return
    listed = ("checkpoint " if len(missing) == 1 else "checkpoints ") + ", ".join(map(str, missing))
    if size == "single":
        how = f"render it first: POST /api/runs/{entry.id}/scenes/{missing[0]}/render"
    else:
        # The scene panel renders single-size frames only; the CLI renders any size.
        how = f"`cac-explain export RUN --what {what} --format {fmt} --size double` renders it"
    raise HTTPException(
        409, f"the rollout of {listed} is not rendered at {width}x{height} yet; {how}"
    )


# A sync def: FastAPI runs it in its threadpool, so figures and videos never block the event loop.
@router.get(
    "/{what}.{fmt}",
    response_class=Response,
    responses={
        **ERRORS,
        200: {"content": {media_type: {} for media_type in dict.fromkeys(MEDIA_TYPES.values())}},
    },
    summary="the export as a file download (what the CLI's `cac-explain export` writes)",
)
def download_export(
    scenes: Scenes,
    entry: Entry,
    what: Annotated[str, Path(description="timeline, curves, stages or rollout")],
    fmt: Annotated[str, Path(description="one of the formats /exports lists for `what`")],
    size: Annotated[FrameSize, Query(description="figure width / frame size")] = "single",
    step: Annotated[
        int | None,
        Query(ge=0, le=MAX_STEP, description="rollout only: the checkpoint (default the last)"),
    ] = None,
) -> Response:
    whats = [w for w in FORMATS if w not in RUN_ONLY_WHATS]
    if what not in whats:
        raise HTTPException(404, f"no export {what!r}; exports: {', '.join(whats)}")
    try:
        row = export_row(what, fmt)
    except ValueError:
        row = None
    if row is None or not _downloadable(row):
        files = [r.format for r in EXPORTS if r.what == what and _downloadable(r)]
        raise HTTPException(
            404,
            f"{what} exports as {', '.join(files)}; not {fmt!r}"
            + (f" (a folder: `cac-explain export RUN --format {fmt} --out DIR`)"
               if row is not None else ""),
        )  # fmt: skip
    if step is not None and what != "rollout":
        raise HTTPException(422, f"step picks a rollout's checkpoint; {what} exports take none")
    if row.needs_rendering:
        checkpoints = _rollout_checkpoints(entry, what, step)
        _require_rendered(scenes, entry, checkpoints, what, fmt, size)
        step = checkpoints[0] if what == "rollout" else None
        errors = rendering_errors()
    else:
        errors = nullcontext()
    # The exporter opens its own reader of the run: the registry's is refreshed by its poller.
    with export_errors(), errors:
        data = export(entry.path, what, fmt, size=size, step=step)
    return Response(
        data,
        media_type=MEDIA_TYPES[fmt],
        headers={
            "Content-Disposition": attachment(
                default_out(entry.run, what, fmt, size=size, step=step).name
            ),
            "Cache-Control": "no-cache",
        },
    )
