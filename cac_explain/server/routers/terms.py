"""The reward's declared terms and their causal weights: per source (the run's causal steps on
D_c, its checkpoints' post hoc rollouts) and step, each term's fit beside the total's."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter
from pydantic import ValidationError

from cac_explain.numbers import finite_or_none
from cac_explain.runs.posthoc import term_fit_records
from cac_explain.server.deps import Entry
from cac_explain.server.http import NOT_FOUND
from cac_explain.server.models import (
    FitColumns,
    RewardTermsDeclared,
    RewardTermsView,
    TermColumns,
    TermFitSeries,
)
from cac_explain.server.registry import ServedRun

router = APIRouter(prefix="/api/runs/{run_id}", tags=["terms"])

# The per-action fields of a causal step record (`causal_step_record`, its `terms` entries
# alike), by the name the API gives them.
_ACTION_FIELDS = {
    "weights": "weights",
    "weights_lo": "weights_lo",
    "weights_hi": "weights_hi",
    "coefficients": "action_coefficients",
    "coefficients_lo": "action_coefficients_lo",
    "coefficients_hi": "action_coefficients_hi",
}
_SHARE_FIELDS = ("variance_share", "variance_share_lo", "variance_share_hi")
NOT_FITTED = "no fit of this term recorded at this step"


def no_fits_reason(task_id: str, recorded: RewardTermsDeclared | None) -> str:
    """Why a run shows no reward-term fits, told apart as the run and its task's table tell it
    (`envs.declared_reward_terms` reads the suite's table without building the task, so no
    simulator loads before the scenes' GL backend is chosen)."""
    from cac_explain.envs import UnknownTaskError, declared_reward_terms

    if recorded is not None:
        names = recorded.names
    else:
        try:
            declared = declared_reward_terms(task_id)
        except UnknownTaskError:
            return f"No reward terms: {task_id} is no task known here, and the run records none."
        if declared is None:
            return (
                f"No reward terms: {task_id} declares none (docs/causal.md names the tasks that "
                "do)."
            )
        names = list(declared.names)
    return (
        f"No reward-term fits yet: {task_id} declares {', '.join(names)}, but the run's causal "
        "steps recorded no fit of them and it has no post hoc fit; `cac-explain term-weights RUN` "
        "makes them at its checkpoints."
    )


def _number(value: Any) -> float | None:
    """A record's number; None where it is missing, not a number or not finite (the run format
    checks no field of a term fit, so a foreign or hand-edited stream may hold anything)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    return finite_or_none(value)


def _count(value: Any) -> int | None:
    return value if type(value) is int else None


def _text(value: Any) -> str | None:
    return value if isinstance(value, str) else None


def _per_action(fit: dict[str, Any], key: str, width: int) -> list[float | None]:
    values = fit.get(key)
    if not isinstance(values, list) or len(values) != width:
        return [None] * width
    return [_number(value) for value in values]


def _columns(fits: list[dict[str, Any] | None], names: list[str]) -> dict[str, Any]:
    """`FitColumns`' fields of one reward's fits, one per step (None: not fitted there)."""
    columns: dict[str, Any] = {}
    for field, key in _ACTION_FIELDS.items():
        rows = [_per_action(fit or {}, key, len(names)) for fit in fits]
        columns[field] = {name: [row[i] for row in rows] for i, name in enumerate(names)}
    columns["n_failed_resamples"] = [_count((fit or {}).get("n_failed_resamples")) for fit in fits]
    columns["fallback_reasons"] = [
        NOT_FITTED if fit is None else _text(fit.get("fallback_reason")) for fit in fits
    ]
    return columns


def _term_fits(record: dict[str, Any]) -> dict[str, dict[str, Any]]:
    terms = record.get("terms")
    if not isinstance(terms, dict):
        return {}
    return {str(name): fit for name, fit in terms.items() if isinstance(fit, dict)}


def term_fit_series(
    fits: list[tuple[int, dict[str, Any]]], names: list[str], declared: list[str]
) -> TermFitSeries:
    """The series of (step, causal step record with its `terms`) pairs: the declared terms in
    their order, then any other term a record fitted."""
    records = [record for _, record in fits]
    found = [name for record in records for name in _term_fits(record)]
    terms = {}
    for term in dict.fromkeys([*declared, *found]):
        per_step = [_term_fits(record).get(term) for record in records]
        shares = {
            field: [None if fit is None else _number(fit.get(field)) for fit in per_step]
            for field in _SHARE_FIELDS
        }
        terms[term] = TermColumns(**_columns(per_step, names), **shares)
    return TermFitSeries(
        steps=[step for step, _ in fits],
        n_samples=[_count(record.get("n_samples")) for record in records],
        n_resamples=[_count(record.get("n_resamples")) for record in records],
        ci_level=[_number(record.get("ci_level")) for record in records],
        method=[_text(record.get("method")) for record in records],
        total=FitColumns(**_columns(list(records), names)),
        terms=terms,
    )


def _declared(entry: ServedRun) -> RewardTermsDeclared | None:
    recorded = entry.run.reward_terms
    if recorded is None:
        return None
    try:
        return RewardTermsDeclared.model_validate(recorded)
    except ValidationError:
        return None  # a foreign or damaged declaration: shown as none rather than a 500


@router.get(
    "/terms",
    response_model=RewardTermsView,
    responses=NOT_FOUND,
    summary="the reward's declared terms and, per source (training's causal steps, post hoc "
    "checkpoint fits) and step, each term's causal weights, coefficients and variance share "
    "with their intervals, column-oriented",
)
def get_terms(entry: Entry) -> RewardTermsView:
    # Read at each request, as /posthoc is: `cac-explain term-weights` writes its fits beside a
    # run that may no longer change, outside the versioned snapshot (whose ETag would hide
    # them). The training fits come from the snapshot's records.
    snapshot = entry.snapshot
    names = list(entry.run.action_names)
    declared = _declared(entry)
    order = [] if declared is None else declared.names
    training = [
        (int(record["step"]), record) for record in snapshot.timeline_records if _term_fits(record)
    ]
    post_hoc = [
        (stored["step"], stored["fit"])
        for stored in term_fit_records(entry.path)
        if type(stored.get("step")) is int
    ]
    reason = None
    if not training and not post_hoc:
        reason = no_fits_reason(entry.run.task_id, declared)
    return RewardTermsView(
        action_names=names,
        declared=declared,
        reason=reason,
        training=term_fit_series(training, names, order),
        post_hoc=term_fit_series(post_hoc, names, order),
    )
