"""Causal discovery of the action -> reward weights B_{a->r|s} (paper Sec. 2, App. E)."""

from cac_explain.causal.dagma import Dagma
from cac_explain.causal.direct_lingam import (
    DegenerateDataError,
    DirectLiNGAM,
    adaptive_lasso_adjacency,
    constant_columns,
)
from cac_explain.causal.weights import (
    METHODS,
    CausalWeights,
    ColumnLayout,
    causal_weights,
    weights_from_reward_row,
)

__all__ = [
    "METHODS",
    "CausalWeights",
    "ColumnLayout",
    "Dagma",
    "DegenerateDataError",
    "DirectLiNGAM",
    "adaptive_lasso_adjacency",
    "causal_weights",
    "constant_columns",
    "weights_from_reward_row",
]
