"""The causal-weight timeline, its stages, and one interval in full (a slider position)."""

from __future__ import annotations

import math
from typing import Annotated

import numpy as np
from fastapi import APIRouter, HTTPException, Path, Query, Request, Response

from cac_explain.numbers import finite_or_none
from cac_explain.server.deps import MAX_STEP, Entry, cached_json
from cac_explain.server.http import NOT_FOUND
from cac_explain.server.models import (
    DimensionWeight,
    EvalPoint,
    IntervalView,
    ObservationCoefficient,
    ObservationEffect,
    StageList,
    Timeline,
)
from cac_explain.server.registry import ServedRun
from cac_explain.server.snapshot import Snapshot

router = APIRouter(prefix="/api/runs/{run_id}", tags=["timeline"])


def _columns(matrix: np.ndarray, names: list[str]) -> dict[str, list[float | None]] | None:
    if not np.isfinite(matrix).any():
        return None
    return {name: [finite_or_none(v) for v in matrix[:, i]] for i, name in enumerate(names)}


def timeline(entry: ServedRun, snapshot: Snapshot) -> Timeline:
    names = entry.run.action_names
    levels = {record.get("ci_level") for record in snapshot.timeline_records} - {None}
    return Timeline(
        steps=snapshot.steps.tolist(),
        step_unit=entry.run.step_unit,
        action_names=names,
        weights={name: snapshot.weights[:, i].tolist() for i, name in enumerate(names)},
        weights_lo=_columns(snapshot.weights_lo, names),
        weights_hi=_columns(snapshot.weights_hi, names),
        ci_level=levels.pop() if len(levels) == 1 else None,
        applied=[record.get("applied") for record in snapshot.timeline_records],
        fallback_reasons=[record.get("fallback_reason") for record in snapshot.timeline_records],
    )


@router.get(
    "/timeline",
    response_model=Timeline,
    responses=NOT_FOUND,
    summary="causal weights per action dimension over env steps",
)
def get_timeline(request: Request, entry: Entry) -> Response:
    return cached_json(request, entry, ("timeline",), lambda s: timeline(entry, s))


@router.get(
    "/stages",
    response_model=StageList,
    responses=NOT_FOUND,
    summary="training stages found in the timeline, when a detector is installed",
)
def get_stages(request: Request, entry: Entry) -> Response:
    def build(snapshot: Snapshot) -> StageList:
        return StageList(
            source="detected" if snapshot.stages else "none",
            reason=snapshot.stage_reason,
            stages=list(snapshot.stages),
        )

    return cached_json(request, entry, ("stages",), build)


def interval_view(entry: ServedRun, snapshot: Snapshot, index: int, top: int) -> IntervalView:
    run = entry.run
    record = snapshot.timeline_records[index]
    step = int(snapshot.steps[index])
    coefficients = snapshot.observation_coefficients[index]
    # NaN (no coefficients recorded) sorts last and is left out.
    order = [i for i in np.argsort(-np.abs(np.nan_to_num(coefficients, nan=-1.0)))[:top]]
    evaluation = snapshot.latest_evaluation(step)
    return IntervalView(
        step=step,
        index=index,
        weights=[
            DimensionWeight(
                name=name,
                weight=float(snapshot.weights[index, i]),
                weight_lo=finite_or_none(snapshot.weights_lo[index, i]),
                weight_hi=finite_or_none(snapshot.weights_hi[index, i]),
                coefficient=finite_or_none(snapshot.action_coefficients[index, i]),
            )
            for i, name in enumerate(run.action_names)
        ],
        top_observations=[
            ObservationCoefficient(name=run.observation_names[i], coefficient=coefficients[i])
            for i in order
            if math.isfinite(coefficients[i])
        ],
        top_effects=_top_effects(record, top),
        ci_level=record.get("ci_level"),
        n_resamples=record.get("n_resamples"),
        n_samples=record.get("n_samples"),
        method=record.get("method"),
        fallback_reason=record.get("fallback_reason"),
        evaluation=None
        if evaluation is None
        else EvalPoint(
            step=evaluation["step"],
            mean_return=evaluation.get("mean_return"),
            success_rate=evaluation.get("success_rate"),
        ),
        checkpoint_step=snapshot.checkpoint_for(step),
        first_checkpoint_step=snapshot.checkpoint_steps[0] if snapshot.checkpoint_steps else None,
        stage=snapshot.stage_at(step),
    )


def _top_effects(record: dict, top: int) -> list[ObservationEffect] | None:
    effects = record.get("effects")
    if not isinstance(effects, list):
        return None
    valid = []
    for effect in effects:
        try:
            valid.append(ObservationEffect.model_validate(effect))
        except ValueError:
            continue  # a foreign or damaged entry: leave it out rather than fail the view
    valid = [effect for effect in valid if math.isfinite(effect.value)]
    return sorted(valid, key=lambda effect: -abs(effect.value))[:top]


@router.get(
    "/intervals/{step}",
    response_model=IntervalView,
    responses=NOT_FOUND,
    summary="one slider position: the interval's weights, top observation coefficients, "
    "latest evaluation, nearest checkpoint and stage",
)
def get_interval(
    request: Request,
    entry: Entry,
    step: Annotated[int, Path(ge=0, le=MAX_STEP, description="a timeline interval's env step")],
    top: Annotated[int, Query(ge=1, le=100, description="observation coefficients to list")] = 8,
) -> Response:
    snapshot = entry.snapshot
    index = snapshot.interval_index(step)
    if index is None:
        nearest = snapshot.nearest_interval_step(step)
        hint = "it has no intervals yet" if nearest is None else f"the nearest is {nearest}"
        raise HTTPException(404, f"run {entry.id!r} has no causal interval at step {step}; {hint}")
    return cached_json(
        request,
        entry,
        ("interval", step, top),
        lambda s: interval_view(entry, s, index, top),
        snapshot,
    )
