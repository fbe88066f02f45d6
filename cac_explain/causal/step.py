"""One causal step: the weights of N_c transitions with their bootstrap intervals and the
standardized observation effects, as the timeline record a run stores.

The trainer's causal step (Algorithm 1, every I steps) and the post-hoc weights of an imported
agent's checkpoints (`importers.sb3`) both call `causal_step_record`, so an imported run's weights
are computed exactly as a CAC run's are.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from cac_explain.causal.uncertainty import bootstrap_causal_weights, grouped_effects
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
) -> tuple[dict[str, Any], CausalWeights]:
    """The timeline fields of one causal step (without `step` and `applied`) and its result.

    `prior`: "sink" (the reward a sink: the adaptive lasso of r on every column), "raw" (ACE's
    own computation, method "ace") or anything else for the method's unconstrained order;
    `bootstrap` resamples (0: none) at `level`, seeded by `random_state`."""
    layout = ColumnLayout(observations.shape[1], actions.shape[1])
    data = layout.stack(observations, actions, rewards)
    method = "ace" if prior == "raw" else method
    sink = prior == "sink"
    result = causal_weights(data, layout, method=method, reward_as_sink=sink)
    record: dict[str, Any] = result.to_record()
    resampled = None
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
    return record, result
