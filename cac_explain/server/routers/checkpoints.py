"""The policy checkpoints of a run (the scenes the slider can show)."""

from __future__ import annotations

from fastapi import APIRouter

from cac_explain.server.deps import Entry
from cac_explain.server.models import Checkpoint, ErrorMessage

router = APIRouter(prefix="/api/runs/{run_id}", tags=["checkpoints"])


@router.get(
    "/checkpoints",
    response_model=list[Checkpoint],
    responses={404: {"model": ErrorMessage}},
    summary="policy checkpoints by step, oldest first",
)
def list_checkpoints(entry: Entry) -> list[Checkpoint]:
    return [Checkpoint(step=step) for step in entry.snapshot.checkpoint_steps]
