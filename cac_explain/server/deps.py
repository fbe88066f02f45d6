"""Dependencies shared by the routers: every service the app holds (created in `create_app`'s
lifespan, reached only through these), the run named in the URL, cached JSON."""

from __future__ import annotations

from collections.abc import Callable
from typing import Annotated

from fastapi import Depends, HTTPException, Path, Request, Response
from pydantic import BaseModel
from starlette.requests import HTTPConnection

from cac_explain.server.comparison_service import ComparisonService
from cac_explain.server.intervention_service import InterventionService
from cac_explain.server.registry import RunRegistry, ServedRun
from cac_explain.server.scene_service import SceneService
from cac_explain.server.snapshot import Snapshot

# Run ids are names the server made up (see RunRegistry._new_id), never paths: the pattern keeps
# anything with a slash or a leading dot out before a lookup is even tried.
RUN_ID_PATTERN = r"^[A-Za-z0-9_-][A-Za-z0-9._-]{0,199}$"
# Steps beyond this cannot be exact in the page's JavaScript numbers (nor fit numpy's int64).
MAX_STEP = 2**53


def get_registry(request: Request) -> RunRegistry:
    return request.app.state.registry


Registry = Annotated[RunRegistry, Depends(get_registry)]


def get_scenes(connection: HTTPConnection) -> SceneService:
    # A connection, not a request: the 3D view's websocket needs the scenes too.
    return connection.app.state.scenes


def get_interventions(request: Request) -> InterventionService:
    return request.app.state.interventions


def get_comparisons(request: Request) -> ComparisonService:
    return request.app.state.comparisons


Scenes = Annotated[SceneService, Depends(get_scenes)]
Interventions = Annotated[InterventionService, Depends(get_interventions)]
Comparisons = Annotated[ComparisonService, Depends(get_comparisons)]


def get_entry(
    registry: Registry,
    run_id: Annotated[str, Path(pattern=RUN_ID_PATTERN, description="a run id from /api/runs")],
) -> ServedRun:
    entry = registry.get(run_id)
    if entry is None:
        known = ", ".join(registry.entries) or "none"
        raise HTTPException(404, f"no run {run_id!r} on this server (runs: {known})")
    return entry


Entry = Annotated[ServedRun, Depends(get_entry)]


def cached_json(
    request: Request,
    entry: ServedRun,
    key: tuple[object, ...],
    build: Callable[[Snapshot], BaseModel],
    snapshot: Snapshot | None = None,
) -> Response:
    """The response for ``key`` built once per run version, with an ETag for cheap re-polls.

    Returning a Response skips FastAPI's re-validation of a model we just built; the route's
    ``response_model`` still documents it in /docs.
    """
    version, body = entry.cached(key, lambda s: build(s).model_dump_json().encode(), snapshot)
    etag = f'"{request.app.state.boot_id}-{entry.id}-{version}"'
    headers = {"ETag": etag, "Cache-Control": "no-cache"}
    if request.headers.get("if-none-match") == etag:
        return Response(status_code=304, headers=headers)
    return Response(body, media_type="application/json", headers=headers)
