"""From transitions to the causal action weights B_{a->r|s} that CAC puts into its entropy.

The data of one causal step is a matrix with one row per transition and the columns
``[observation..., action..., reward]`` (the layout of the official ACE code). DirectLiNGAM (or
lingam, or linear Dagma: `METHODS`) runs on it; the reward row of the adjacency matrix, restricted
to the action columns, becomes the weight vector by ``softmax(row) * dim_A`` (as in ACE), so the
weights are non-negative, average 1, and uniform weights (all 1) give plain SAC.

Degenerate data never reaches the agent as NaN: constant columns are dropped (their coefficients
are 0, and `dropped_columns` names them); NaN/inf, a constant reward, too few samples, or a fit
that fails numerically (or a Dagma graph with a cycle) give uniform weights with
`fallback_reason` saying why.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cac_explain.causal.dagma import Dagma
from cac_explain.causal.direct_lingam import (
    DegenerateDataError,
    DirectLiNGAM,
    adaptive_lasso_adjacency,
    constant_columns,
)
from cac_explain.causal.methods import METHODS, Method


@dataclass(frozen=True)
class ColumnLayout:
    """Columns of a causal-step matrix: observations, then actions, then the reward."""

    n_observations: int
    n_actions: int

    @property
    def n_columns(self) -> int:
        return self.n_observations + self.n_actions + 1

    @property
    def action_columns(self) -> slice:
        return slice(self.n_observations, self.n_observations + self.n_actions)

    @property
    def reward_column(self) -> int:
        return self.n_observations + self.n_actions

    def stack(
        self, observations: np.ndarray, actions: np.ndarray, rewards: np.ndarray
    ) -> np.ndarray:
        """The causal-step matrix of a batch of transitions."""
        data = np.column_stack(
            [
                np.asarray(observations, dtype=np.float64).reshape(len(observations), -1),
                np.asarray(actions, dtype=np.float64).reshape(len(actions), -1),
                np.asarray(rewards, dtype=np.float64).reshape(-1),
            ]
        )
        if data.shape[1] != self.n_columns:
            raise ValueError(f"expected {self.n_columns} columns, got {data.shape[1]}")
        return data


@dataclass(frozen=True)
class CausalWeights:
    """The outcome of one causal step."""

    weights: np.ndarray  # (n_actions,), non-negative, mean 1
    action_coefficients: np.ndarray  # reward row of B over the action columns
    observation_coefficients: np.ndarray  # reward row of B over the observation columns
    n_samples: int
    seconds: float
    method: str
    reward_as_sink: bool
    dropped_columns: tuple[int, ...] = ()
    fallback_reason: str | None = None
    causal_order: tuple[int, ...] | None = None  # layout column indices, when an order was searched
    reward_position: int | None = field(default=None)  # the reward's place in that order

    @property
    def is_fallback(self) -> bool:
        return self.fallback_reason is not None

    def to_record(self) -> dict[str, Any]:
        """A JSON-serialisable dict (the run store's timeline record fields)."""
        return {
            "weights": self.weights.tolist(),
            "action_coefficients": self.action_coefficients.tolist(),
            "observation_coefficients": self.observation_coefficients.tolist(),
            "n_samples": self.n_samples,
            "seconds": self.seconds,
            "method": self.method,
            "reward_as_sink": self.reward_as_sink,
            "dropped_columns": list(self.dropped_columns),
            "fallback_reason": self.fallback_reason,
            "causal_order": None if self.causal_order is None else list(self.causal_order),
            "reward_position": self.reward_position,
        }


def weights_from_reward_row(action_coefficients: np.ndarray) -> np.ndarray:
    """ACE's transform: ``softmax(B_{a->r}) * dim_A`` (non-negative, averaging 1)."""
    row = np.asarray(action_coefficients, dtype=np.float64)
    z = np.exp(row - row.max())
    return z / z.sum() * row.size


def causal_weights(
    data: np.ndarray,
    layout: ColumnLayout,
    *,
    method: Method = "directlingam",
    reward_as_sink: bool = False,
) -> CausalWeights:
    """Run one causal step on `data` (rows: transitions, columns: `layout`).

    reward_as_sink: declare that the reward causes nothing (prior knowledge). For the LiNGAM
    methods its row is then the adaptive-lasso regression of r on every other non-constant column,
    and no order is searched; Dagma holds every edge out of the reward at 0 during its fit.
    """
    if method not in METHODS:
        raise ValueError(f"unknown causal method {method!r}; choose from {METHODS}")
    start = time.perf_counter()
    data = np.asarray(data, dtype=np.float64)
    if data.ndim != 2 or data.shape[1] != layout.n_columns:
        raise ValueError(
            f"data must have shape (n, {layout.n_columns}) for {layout}, got {data.shape}"
        )
    n_samples = data.shape[0]

    def fallback(reason: str, dropped: tuple[int, ...] = ()) -> CausalWeights:
        return CausalWeights(
            weights=np.ones(layout.n_actions),
            action_coefficients=np.zeros(layout.n_actions),
            observation_coefficients=np.zeros(layout.n_observations),
            n_samples=n_samples,
            seconds=time.perf_counter() - start,
            method=method,
            reward_as_sink=reward_as_sink,
            dropped_columns=dropped,
            fallback_reason=reason,
        )

    bad_rows = int((~np.isfinite(data).all(axis=1)).sum())
    if bad_rows:
        return fallback(f"{bad_rows} of {n_samples} transitions contain NaN or inf")
    if method == "ace":
        # The ACE code's computation as it is: lingam on every raw column, constant ones included.
        kept, dropped = list(range(layout.n_columns)), ()
        row, order = _reward_row(data, "lingam", reward_as_sink)
    else:
        outcome = _fit_varying_columns(data, layout, method, reward_as_sink)
        if isinstance(outcome[0], str):
            return fallback(*outcome)
        row, order, kept, dropped = outcome
    if not np.isfinite(row).all():
        return fallback("causal discovery returned a non-finite reward row", dropped)

    full_row = np.zeros(layout.n_columns)
    full_row[kept] = row
    action_coefficients = full_row[layout.action_columns]
    causal_order = None if order is None else tuple(kept[k] for k in order)
    return CausalWeights(
        weights=weights_from_reward_row(action_coefficients),
        action_coefficients=action_coefficients,
        observation_coefficients=full_row[: layout.n_observations],
        n_samples=n_samples,
        seconds=time.perf_counter() - start,
        method=method,
        reward_as_sink=reward_as_sink,
        dropped_columns=dropped,
        causal_order=causal_order,
        reward_position=None if causal_order is None else causal_order.index(layout.reward_column),
    )


def _fit_varying_columns(
    data: np.ndarray, layout: ColumnLayout, method: str, reward_as_sink: bool
) -> tuple[np.ndarray, list[int] | None, list[int], tuple[int, ...]] | tuple[str, tuple[int, ...]]:
    """The reward row fitted on the varying columns: (row, order, kept, dropped), or
    (reason, dropped) when no fit is possible."""
    n_samples = data.shape[0]
    constant = np.flatnonzero(constant_columns(data)) if n_samples else np.arange(0)
    dropped = tuple(int(c) for c in constant)
    if layout.reward_column in dropped:
        return "the reward is constant over the sample", dropped
    actions = range(layout.action_columns.start, layout.action_columns.stop)
    if all(a in dropped for a in actions):
        return "every action column is constant over the sample", dropped

    kept = [c for c in range(layout.n_columns) if c not in dropped]
    while True:
        if n_samples <= len(kept) + 1:
            return f"{n_samples} transitions are too few for {len(kept)} varying columns", dropped
        try:
            row, order = _reward_row(data[:, kept], method, reward_as_sink)
            return row, order, kept, dropped
        except _NoDagError as error:
            return f"causal discovery failed: {error}", dropped
        except DegenerateDataError as error:
            # An observation that is an exact linear function of others carries nothing new.
            collinear = [kept[c] for c in error.columns]
            if not collinear or any(c >= layout.n_observations for c in collinear):
                return f"causal discovery failed: {error}", dropped
            dropped = tuple(sorted((*dropped, *collinear)))
            kept = [c for c in kept if c not in collinear]


class _NoDagError(RuntimeError):
    """A score-based method ended on a graph with a cycle, which has no causal reward row."""


def _reward_row(
    data: np.ndarray, method: str, reward_as_sink: bool
) -> tuple[np.ndarray, list[int] | None]:
    """The reward (last column) row of the adjacency matrix, and the causal order if searched."""
    reward = data.shape[1] - 1
    if method == "lingam":
        import lingam

        prior = None
        if reward_as_sink:
            prior = -np.ones((reward + 1, reward + 1))
            prior[:reward, reward] = 0  # the reward reaches no other variable
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            model = lingam.DirectLiNGAM(prior_knowledge=prior).fit(data)
        return model.adjacency_matrix_[reward], [int(c) for c in model.causal_order_]
    if method == "dagma":
        model = Dagma(sinks=[reward] if reward_as_sink else ()).fit(data)
        if not model.is_dag_:
            raise _NoDagError(f"Dagma's thresholded graph has a cycle (h = {model.h_final_:.2e})")
        return model.adjacency_matrix_[reward], model.causal_order_
    if reward_as_sink:
        order = list(range(reward + 1))  # any order with the reward last gives the same row
        return adaptive_lasso_adjacency(data, order, [reward])[reward], None
    model = DirectLiNGAM(rows=[reward]).fit(data)
    return model.adjacency_matrix_[reward], list(model.causal_order_)
