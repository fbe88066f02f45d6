"""The runs this server shows."""

from __future__ import annotations

from fastapi import APIRouter, Request, Response

from cac_explain.runs.layout import held_flock_inodes
from cac_explain.server.deps import Entry, Registry, cached_json
from cac_explain.server.models import ErrorMessage, RunDetail, RunSummary

router = APIRouter(prefix="/api/runs", tags=["runs"])


@router.get("", response_model=list[RunSummary], summary="every run served, in discovery order")
def list_runs(registry: Registry) -> list[RunSummary]:
    held = held_flock_inodes()  # /proc/locks read once for the whole list
    return [entry.summary(held) for entry in list(registry.entries.values())]


@router.get(
    "/{run_id}",
    response_model=RunDetail,
    responses={404: {"model": ErrorMessage}},
    summary="one run: names of its dimensions, config, progress signals, reader warnings",
)
def get_run(request: Request, entry: Entry) -> Response:
    return cached_json(request, entry, ("detail",), lambda _: entry.detail())
