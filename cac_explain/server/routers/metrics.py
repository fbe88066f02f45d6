"""Evaluation metrics: return, success rate and the task's progress signals over training."""

from __future__ import annotations

import math

from fastapi import APIRouter, Request, Response

from cac_explain.runs.episodes import episodes_between
from cac_explain.server.deps import Entry, cached_json
from cac_explain.server.models import (
    ErrorMessage,
    EvalMetrics,
    Exploration,
    PosthocEvaluations,
    PosthocProtocol,
)
from cac_explain.server.registry import ServedRun
from cac_explain.server.snapshot import Snapshot

router = APIRouter(prefix="/api/runs/{run_id}", tags=["metrics"])


def _optional_float(value: object) -> float | None:
    """A number of a record, None where it is missing, not a number or not finite (a foreign or
    older stream)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    return float(value) if math.isfinite(value) else None


def eval_metrics(snapshot: Snapshot) -> EvalMetrics:
    records = snapshot.eval_records
    components = snapshot.reward_component_names()
    # Each evaluation's training episodes: those that ended since the evaluation before, so the
    # exploring policy's success is read beside the evaluated one's at the same steps.
    episodes, successes = episodes_between(snapshot.training_episodes, snapshot.eval_steps)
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
        training_episodes=episodes.tolist(),
        training_success=[
            int(k) / int(n) if n else None for k, n in zip(successes, episodes, strict=True)
        ],
    )


@router.get(
    "/metrics",
    response_model=EvalMetrics,
    responses={404: {"model": ErrorMessage}},
    summary="evaluation points, column-oriented",
)
def get_metrics(request: Request, entry: Entry) -> Response:
    return cached_json(request, entry, ("metrics",), eval_metrics)


@router.get(
    "/posthoc",
    response_model=PosthocEvaluations,
    responses={404: {"model": ErrorMessage}},
    summary="the post hoc evaluations stored in the run (cac-explain evaluate), per checkpoint",
)
def get_posthoc(entry: Entry) -> PosthocEvaluations:
    # Read at each request: `cac-explain evaluate` writes them beside a run that may no longer
    # change, so they are outside the run's versioned snapshot. A few small files.
    counts = entry.run.posthoc_checkpoints
    protocols = {}
    for protocol, rows in counts.groupby("protocol"):
        protocols[str(protocol)] = PosthocProtocol(
            steps=rows["step"].astype(int).tolist(),
            episodes=rows["episodes"].astype(int).tolist(),
            successes=[None if math.isnan(k) else int(k) for k in rows["successes"]],
            mean_return=rows["mean_return"].astype(float).tolist(),
        )
    return PosthocEvaluations(protocols=protocols)


def exploration(entry: ServedRun, snapshot: Snapshot) -> Exploration:
    records = snapshot.train_records
    names = list(entry.run.action_names)

    def per_dim(key: str) -> dict[str, list[float | None]]:
        columns: dict[str, list[float | None]] = {name: [] for name in names}
        for record in records:
            values = record.get(key) or [None] * len(names)
            for name, value in zip(names, values, strict=True):
                columns[name].append(_optional_float(value))
        return columns

    return Exploration(
        steps=[record["step"] for record in records],
        algo=entry.run.algo,
        action_names=names,
        weights_applied=entry.run.weights_applied,
        alpha=[_optional_float(record.get("alpha")) for record in records],
        entropy=[_optional_float(record.get("entropy")) for record in records],
        weighted_entropy=[_optional_float(record.get("weighted_entropy")) for record in records],
        entropy_per_dim=per_dim("entropy_per_dim"),
        log_std_per_dim=per_dim("log_std_per_dim"),
    )


@router.get(
    "/exploration",
    response_model=Exploration,
    responses={404: {"model": ErrorMessage}},
    summary="per-dimension policy entropy and log std, the temperature and the (weighted) entropy "
    "over training, from the train records",
)
def get_exploration(request: Request, entry: Entry) -> Response:
    return cached_json(request, entry, ("exploration",), lambda s: exploration(entry, s))
