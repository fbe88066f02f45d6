"""Evaluation metrics: return, success rate and the task's progress signals over training."""

from __future__ import annotations

from fastapi import APIRouter, Request, Response

from cac_explain.server.deps import Entry, cached_json
from cac_explain.server.models import ErrorMessage, EvalMetrics
from cac_explain.server.state import Snapshot

router = APIRouter(prefix="/api/runs/{run_id}", tags=["metrics"])


def _optional_float(value: object) -> float | None:
    return None if value is None else float(value)


def eval_metrics(snapshot: Snapshot) -> EvalMetrics:
    records = snapshot.eval_records
    components = snapshot.reward_component_names()
    return EvalMetrics(
        steps=[record["step"] for record in records],
        mean_return=[_optional_float(record.get("mean_return")) for record in records],
        success_rate=[_optional_float(record.get("success_rate")) for record in records],
        reward_components={
            name: [
                _optional_float((record.get("reward_components") or {}).get(name))
                for record in records
            ]
            for name in components
        },
    )


@router.get(
    "/metrics",
    response_model=EvalMetrics,
    responses={404: {"model": ErrorMessage}},
    summary="evaluation points, column-oriented",
)
def get_metrics(request: Request, entry: Entry) -> Response:
    return cached_json(request, entry, ("metrics",), eval_metrics)
