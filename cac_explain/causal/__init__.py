"""Causal discovery of the action -> reward weights B_{a->r|s} (paper Sec. 2, App. E).

The library stands on its own (it imports nothing from the run store), and its names are
imported on first use (PEP 562): `causal.methods` is read by the run's configuration and the
command line, which should not pay for importing torch.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from cac_explain.causal.methods import METHODS
from cac_explain.lazy import lazy_attributes

_EXPORTS = {
    "Dagma": "dagma",
    "DegenerateDataError": "direct_lingam",
    "DirectLiNGAM": "direct_lingam",
    "adaptive_lasso_adjacency": "direct_lingam",
    "constant_columns": "direct_lingam",
    "CausalWeights": "weights",
    "ColumnLayout": "weights",
    "causal_weights": "weights",
    "weights_from_reward_row": "weights",
}
__getattr__ = lazy_attributes(__name__, _EXPORTS)

if TYPE_CHECKING:
    from cac_explain.causal.dagma import Dagma
    from cac_explain.causal.direct_lingam import (
        DegenerateDataError,
        DirectLiNGAM,
        adaptive_lasso_adjacency,
        constant_columns,
    )
    from cac_explain.causal.weights import (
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
