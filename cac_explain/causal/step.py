"""One causal step: the weights of N_c transitions with their bootstrap intervals and the
standardized observation effects, as the timeline record a run stores.

The trainer's causal step (Algorithm 1, every I steps) and the post-hoc weights of an imported
agent's checkpoints (`importers.sb3`) both call `causal_step_record`, so an imported run's weights
are computed exactly as a CAC run's are. Given the reward's terms, the step fits each of them
beside the total (`causal.terms`) and records them under "terms".
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from cac_explain.causal.terms import check_term_settings, term_weights
from cac_explain.causal.uncertainty import (
    BootstrapWeights,
    bootstrap_causal_weights,
    grouped_effects,
)
from cac_explain.causal.weights import CausalWeights, ColumnLayout, causal_weights


def causal_step_record(
    observations: np.ndarray,
    actions: np.ndarray,
    rewards: np.ndarray,
    observation_names: Sequence[str],
    *,
    method: str,
    prior: str,
    bootstrap: int,
    level: float,
    random_state: Any,
    terms: Mapping[str, np.ndarray] | None = None,
) -> tuple[dict[str, Any], CausalWeights]:
    """The timeline fields of one causal step (without `step` and `applied`) and its result.

    `prior`: "sink" (the reward a sink: the adaptive lasso of r on every column), "raw" (ACE's
    own computation, method "ace") or anything else for the method's unconstrained order;
    `bootstrap` resamples (0: none) at `level`, seeded by `random_state`.

    `terms` (term name -> one value per transition): the reward's terms, each fitted on the same
    columns, order and resamples as the total; the record gains "terms", one
    `TermWeights.to_record()` per name, and its other fields are the same with terms or without.
    Prior "raw" and method "dagma" offer no terms (ValueError, before any fit)."""
    if terms is not None:
        check_term_settings(method, prior)
    layout = ColumnLayout(observations.shape[1], actions.shape[1])
    data = layout.stack(observations, actions, rewards)
    method = "ace" if prior == "raw" else method
    sink = prior == "sink"
    result = causal_weights(data, layout, method=method, reward_as_sink=sink)
    record: dict[str, Any] = result.to_record()
    resampled = None
    resamples: BootstrapWeights | None = None
    if bootstrap and not result.is_fallback:
        resamples = bootstrap_causal_weights(
            data, layout, bootstrap, method=method, reward_as_sink=sink, level=level,
            random_state=random_state,
        )  # fmt: skip
        record.update(resamples.to_record())
        resampled = resamples.observation_coefficients
    record["effects"] = [
        effect.to_record()
        for effect in grouped_effects(
            observations, rewards, observation_names, result.observation_coefficients,
            resampled, level,
        )
    ]  # fmt: skip
    if terms is not None:
        record["terms"] = {
            term.name: term.to_record()
            for term in term_weights(data, layout, terms, result, resamples)
        }
    return record, result
