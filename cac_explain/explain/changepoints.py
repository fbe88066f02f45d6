"""Change points of a vector time series: exact least-squares segmentation with a BIC penalty.

The causal-weight timeline is short (one row per causal interval: ~200 rows for a million steps at
I = 5000) and low-dimensional (one column per action), so the optimal segmentation of every size
can be computed exactly by dynamic programming in well under a second; no search heuristic
(binary segmentation, bottom-up merging) is needed. See docs/export.md for why this model.
"""

from __future__ import annotations

import itertools

import numpy as np

# Normal-consistency factor of the median absolute deviation.
_MAD_TO_SIGMA = 1.4826
# Below this, a noise scale is treated as "no noise": weights are O(1) (their mean is 1), so a
# thousandth of a weight unit is far under any change worth a stage.
NOISE_FLOOR = 1e-3


def noise_scale(values: np.ndarray) -> np.ndarray:
    """Per-column noise standard deviation, robust to the jumps it is meant to find.

    Differences of neighbouring rows cancel a piecewise-constant signal except at its few jumps,
    so the MAD of the first differences estimates sqrt(2) * sigma without being pulled by them.
    """
    if len(values) < 2:
        return np.full(values.shape[1], NOISE_FLOOR)
    differences = np.diff(values, axis=0)
    mad = np.median(np.abs(differences - np.median(differences, axis=0)), axis=0)
    return np.maximum(_MAD_TO_SIGMA * mad / np.sqrt(2.0), NOISE_FLOOR)


def _segment_costs(values: np.ndarray) -> np.ndarray:
    """costs[i, j]: squared error of rows i..j-1 around their mean (inf where j <= i)."""
    n = len(values)
    sums = np.vstack([np.zeros(values.shape[1]), np.cumsum(values, axis=0)])
    squares = np.concatenate([[0.0], np.cumsum(np.sum(values**2, axis=1))])
    starts, ends = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
    lengths = ends - starts
    explained = np.zeros((n + 1, n + 1))
    for column in range(values.shape[1]):  # one column at a time keeps memory at n^2
        explained += (sums[None, :, column] - sums[:, None, column]) ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        costs = (squares[None, :] - squares[:, None]) - explained / lengths
    costs[lengths <= 0] = np.inf
    return np.maximum(costs, 0.0)  # rounding can leave -1e-16 for a constant segment


def find_change_points(
    values: np.ndarray,
    *,
    max_segments: int = 6,
    min_size: int = 2,
    penalty: float | None = None,
    min_shift: float = 0.0,
) -> list[int]:
    """Row indices where a new segment starts (sorted, never 0), for rows of ``values``.

    Each column is scaled by its robust noise scale, then for every number of segments
    k = 1..max_segments the least-squares optimal split (segments of at least ``min_size`` rows)
    is found exactly; the k kept minimises cost + penalty * (k - 1). The default penalty is BIC's
    for a Gaussian mean shift with known variance: each change point costs (d + 1) * log(n)
    (d new means and one location). With ``min_shift``, a split is kept only if at every change
    point some column's mean moves by at least that much (in the input's units): a statistically
    clear but tiny shift (weights of 1.00 -> 1.02 measured with almost no noise) is no stage.
    """
    values = np.asarray(values, dtype=np.float64)
    if values.ndim == 1:
        values = values[:, None]
    n, dims = values.shape
    if n < 2 * min_size or max_segments < 2:
        return []
    if penalty is None:
        penalty = (dims + 1) * np.log(n)
    scaled = (values - values.mean(axis=0)) / noise_scale(values)
    costs = _segment_costs(scaled)
    max_segments = min(max_segments, n // min_size)

    # best[k, j]: least cost of splitting rows 0..j-1 into k + 1 segments; back[k, j]: where the
    # last of them starts.
    best = np.full((max_segments, n + 1), np.inf)
    back = np.zeros((max_segments, n + 1), dtype=np.int64)
    best[0, min_size:] = costs[0, min_size:]
    for k in range(1, max_segments):
        for end in range((k + 1) * min_size, n + 1):
            starts = np.arange(k * min_size, end - min_size + 1)
            totals = best[k - 1, starts] + costs[starts, end]
            choice = int(np.argmin(totals))
            best[k, end] = totals[choice]
            back[k, end] = starts[choice]

    scores = best[:, n] + penalty * np.arange(max_segments)
    for segments in np.argsort(scores, kind="stable"):
        if segments == 0:
            return []
        change_points = _backtrack(back, int(segments), n)
        if _shifts_enough(values, change_points, min_shift):
            return change_points
    return []


def _backtrack(back: np.ndarray, segments: int, n: int) -> list[int]:
    change_points = []
    end = n
    for k in range(segments, 0, -1):
        end = int(back[k, end])
        change_points.append(end)
    return sorted(change_points)


def _shifts_enough(values: np.ndarray, change_points: list[int], min_shift: float) -> bool:
    bounds = [0, *change_points, len(values)]
    means = [values[a:b].mean(axis=0) for a, b in itertools.pairwise(bounds)]
    return all(
        np.max(np.abs(after - before)) >= min_shift for before, after in itertools.pairwise(means)
    )
