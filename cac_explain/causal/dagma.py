"""Linear DAGMA (Bello et al. 2022), the paper's alternative causal method (App. G.2).

A thin sklearn-like wrapper of ``dagma.linear.DagmaLinear`` (package ``dagma`` 1.1.1) that

* silences the package's tqdm bar (it has no switch for it),
* standardises the columns by default: the l2 score ``||X - XW||^2`` and the constants ``lambda1``
  (l1 penalty) and ``w_threshold`` are absolute, so on raw robot columns (positions in metres,
  rewards up to 10) they would mean something different for every column. The fitted matrix is
  mapped back to the raw units, ``B[i, j] = B_std[i, j] * sd_i / sd_j``, so that its entries mean
  what DirectLiNGAM's do (the change of x_i per unit of x_j),
* takes "x_k causes nothing" as prior knowledge (`sinks`): the package zeroes the excluded
  entries of W after every gradient step (its `exclude_edges`), so those edges stay exactly 0.

Conventions: Dagma's ``W[i, j]`` is the edge i -> j; here, as in lingam,
``adjacency_matrix_[i, j]`` is the effect of x_j on x_i (``B = W.T``).
"""

from __future__ import annotations

import contextlib
import functools
from collections.abc import Iterator, Sequence

import numpy as np

from cac_explain.causal.direct_lingam import validated_data

# Dagma's published defaults are T = 5 outer steps of 30,000 Adam iterations (60,000 for the last).
# Each iteration costs one d x d inverse whatever n is, so a fit takes seconds at d = 44; these
# cheaper defaults (measured in docs/causal.md) keep the graphs the tests know.
DEFAULT_T = 4
DEFAULT_WARM_ITER = 10_000
DEFAULT_MAX_ITER = 20_000


@contextlib.contextmanager
def _silent_progress_bar() -> Iterator[None]:
    import dagma.linear
    from tqdm.auto import tqdm

    original = dagma.linear.tqdm
    dagma.linear.tqdm = functools.partial(tqdm, disable=True)
    try:
        yield
    finally:
        dagma.linear.tqdm = original


class Dagma:
    """Linear DAGMA with the l2 score.

    Parameters
    ----------
    lambda1, w_threshold, T, mu_init, mu_factor, s, warm_iter, max_iter, lr, checkpoint :
        ``DagmaLinear.fit``'s arguments (after standardisation when `standardize`); `checkpoint`
        is how often (iterations) the objective is checked for convergence (relative change 1e-6).
    sinks : sequence of int
        Variables declared to cause nothing: every edge out of them is held at exactly 0.
    standardize : bool
        Fit on standardised columns and map the result back to raw units (see the module doc).
        False fits the raw columns, as ``DagmaLinear`` does.

    Attributes
    ----------
    adjacency_matrix_ : array (n_features, n_features); ``B[i, j]`` is the effect of x_j on x_i,
        in the raw units of the data, after thresholding.
    causal_order_ : list of int, a topological order of the thresholded graph; None if the
        thresholded graph has a cycle (`is_dag_` False).
    is_dag_ : bool
    h_final_ : float, the acyclicity function before thresholding (0 for an exact DAG).
    score_final_ : float, the l2 score before thresholding (on standardised data if standardised).
    """

    def __init__(
        self,
        lambda1: float = 0.03,
        w_threshold: float = 0.3,
        T: int = DEFAULT_T,
        mu_init: float = 1.0,
        mu_factor: float = 0.1,
        s: float | Sequence[float] = (1.0, 0.9, 0.8, 0.7, 0.6),
        warm_iter: int = DEFAULT_WARM_ITER,
        max_iter: int = DEFAULT_MAX_ITER,
        lr: float = 3e-4,
        checkpoint: int = 1000,
        sinks: Sequence[int] = (),
        standardize: bool = True,
    ) -> None:
        self.lambda1 = lambda1
        self.w_threshold = w_threshold
        self.T = T
        self.mu_init = mu_init
        self.mu_factor = mu_factor
        self.s = s
        self.warm_iter = warm_iter
        self.max_iter = max_iter
        self.lr = lr
        self.checkpoint = checkpoint
        self.sinks = sinks
        self.standardize = standardize

    def fit(self, X: np.ndarray) -> Dagma:
        from cac_explain.extras import require

        require("dagma", "the dagma causal method")
        from dagma.linear import DagmaLinear

        X = validated_data(X)
        n_features = X.shape[1]
        sinks = sorted({int(k) for k in self.sinks})
        if any(not 0 <= k < n_features for k in sinks):
            raise ValueError(f"sinks must lie in [0, {n_features}), got {sinks}")
        centred = X - X.mean(axis=0)
        scale = centred.std(axis=0) if self.standardize else np.ones(n_features)
        excluded = tuple((k, j) for k in sinks for j in range(n_features) if j != k)
        # DagmaLinear.fit takes a list of s values (it pads and edits it in place) or one number.
        s = [float(v) for v in self.s] if isinstance(self.s, Sequence) else float(self.s)
        model = DagmaLinear(loss_type="l2")
        with _silent_progress_bar():
            W = model.fit(
                centred / scale,  # a new array: DagmaLinear centres its input in place
                lambda1=self.lambda1,
                w_threshold=self.w_threshold,
                T=int(self.T),
                mu_init=self.mu_init,
                mu_factor=self.mu_factor,
                s=s,
                warm_iter=int(self.warm_iter),
                max_iter=int(self.max_iter),
                lr=self.lr,
                checkpoint=int(self.checkpoint),
                exclude_edges=excluded or None,
            )
        B = W.T * scale[:, None] / scale[None, :]
        self.adjacency_matrix_ = B
        self.causal_order_ = topological_order(B)
        self.is_dag_ = self.causal_order_ is not None
        self.h_final_ = float(model.h_final)
        self.score_final_ = float(model.score_final)
        return self


def topological_order(adjacency: np.ndarray) -> list[int] | None:
    """A causal order of the graph ``adjacency[i, j] != 0`` (edge j -> i), None if it has a cycle.
    Among variables whose parents are all placed, the lowest index goes first."""
    parents = np.asarray(adjacency) != 0
    n = parents.shape[0]
    placed = np.zeros(n, dtype=bool)
    order: list[int] = []
    for _ in range(n):
        ready = np.flatnonzero(~placed & ~(parents & ~placed[None, :]).any(axis=1))
        if ready.size == 0:
            return None
        order.append(int(ready[0]))
        placed[ready[0]] = True
    return order
