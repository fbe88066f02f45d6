"""A run's stage checks: the interventional checks stored at the start of each of its stages
(`cac-explain stage-checks`), aggregated over them (docs/intervention.md)."""

from __future__ import annotations

from fastapi import APIRouter

from cac_explain.server.deps import Entry
from cac_explain.server.http import NOT_FOUND
from cac_explain.server.models import RunStageChecks

router = APIRouter(prefix="/api/runs/{run_id}", tags=["stage checks"])


@router.get(
    "/stage-checks",
    response_model=RunStageChecks,
    responses=NOT_FOUND,
    summary="the checks stored at the starts of the run's stages (those of /stages), "
    "aggregated over its stages",
)
def get_stage_checks(entry: Entry) -> RunStageChecks:
    from cac_explain.explain.stage_checks import aggregate, stage_pairs

    wanted, done = stage_pairs([entry.stage_check_run()], entry.snapshot.stages)
    return RunStageChecks(run_id=entry.id, checks=aggregate(done, len(wanted)))
