"""Change points of a vector time series: least-squares segmentation with a BIC penalty.

The causal-weight timeline is short (one row per causal interval: ~200 rows for a million steps at
I = 5000) and low-dimensional (one column per action), so up to ``EXACT_ROWS`` rows the optimal
segmentation of every size is computed exactly by dynamic programming over every row boundary.
Longer timelines (a run with 10k intervals) would cost O(n^2) time and memory that way, so the
same search runs on a grid of about ``GRID_CELLS`` cells and is then repeated on the grid plus
every row near the change points it found. See docs/export.md for why this model.
"""

from __future__ import annotations

import itertools

import numpy as np

# Normal-consistency factor of the median absolute deviation.
_MAD_TO_SIGMA = 1.4826
# Below this, a noise scale is treated as "no noise": weights are O(1) (their mean is 1), so a
# thousandth of a weight unit is far under any change worth a stage.
NOISE_FLOOR = 1e-3
# Up to this many rows every row boundary is searched: the DP's (n+1)^2 matrices stay under 10 MB
# and the search under a tenth of a second.
EXACT_ROWS = 1000
# Longer series are searched first on a grid of this many cells, then within REACH cells of the
# change points found, on a grid REFINE_FACTOR times finer, until every row is searched; then at
# most POLISH_ROUNDS times more within REACH rows of them. Checked against the exact search on
# random planted series in docs/hardening.md.
GRID_CELLS = 400
REFINE_FACTOR = 16
REACH = 3
POLISH_ROUNDS = 5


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


def _segment_costs(sums: np.ndarray, squares: np.ndarray, bounds: np.ndarray) -> np.ndarray:
    """costs[i, j]: squared error of rows bounds[i]..bounds[j]-1 around their mean (inf where
    j <= i), from the prefix sums of the rows and of their squared norms."""
    at_sums, at_squares = sums[bounds], squares[bounds]
    lengths = bounds[None, :] - bounds[:, None]
    explained = np.zeros((len(bounds), len(bounds)))
    for column in range(sums.shape[1]):  # one column at a time keeps memory at m^2
        explained += (at_sums[None, :, column] - at_sums[:, None, column]) ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        costs = (at_squares[None, :] - at_squares[:, None]) - explained / lengths
    costs[lengths <= 0] = np.inf
    return np.maximum(costs, 0.0)  # rounding can leave -1e-16 for a constant segment


def _optimal_splits(
    sums: np.ndarray, squares: np.ndarray, bounds: np.ndarray, max_segments: int, min_size: int
) -> tuple[np.ndarray, list[list[int]]]:
    """For k = 1..max_segments, the least squared error of splitting all rows into k segments of
    at least ``min_size`` rows that start and end at ``bounds`` (sorted, from 0 to n), and the
    change points of that split (empty where no such split exists: its cost is inf)."""
    costs = _segment_costs(sums, squares, bounds)
    costs[bounds[None, :] - bounds[:, None] < min_size] = np.inf
    # best[k, j]: least cost of splitting rows 0..bounds[j]-1 into k + 1 segments; back[k, j]:
    # the bound where the last of them starts. argmin takes the first of equal totals, the split
    # whose last segment starts earliest.
    best = np.empty((max_segments, len(bounds)))
    back = np.zeros((max_segments, len(bounds)), dtype=np.int64)
    best[0] = costs[0]
    for k in range(1, max_segments):
        totals = best[k - 1][:, None] + costs
        back[k] = np.argmin(totals, axis=0)
        best[k] = totals[back[k], np.arange(len(bounds))]
    splits = []
    for k in range(max_segments):
        change_points: list[int] = []
        end = len(bounds) - 1
        if np.isfinite(best[k, -1]):
            for layer in range(k, 0, -1):
                end = int(back[layer, end])
                change_points.append(int(bounds[end]))
        splits.append(sorted(change_points))
    return best[:, -1], splits


def _search(
    scaled: np.ndarray, max_segments: int, min_size: int, exact: bool
) -> tuple[np.ndarray, list[list[int]]]:
    n = len(scaled)
    sums = np.vstack([np.zeros(scaled.shape[1]), np.cumsum(scaled, axis=0)])
    squares = np.concatenate([[0.0], np.cumsum(np.sum(scaled**2, axis=1))])
    if exact:
        return _optimal_splits(sums, squares, np.arange(n + 1), max_segments, min_size)
    width = -(-n // GRID_CELLS)
    grid = np.unique(np.r_[np.arange(0, n, width), n])
    found = _optimal_splits(sums, squares, grid, max_segments, min_size)

    def around(splits: list[list[int]], reach: int, stride: int) -> np.ndarray:
        # The grid and the change points themselves stay in, so no round is worse than the last.
        points = sorted({p for split in splits for p in split})
        near = [np.arange(max(0, p - reach), min(n, p + reach) + 1, stride) for p in points]
        return np.unique(np.concatenate([grid, points, *near]))

    # Each round searches every `stride`-th row within a few `width`s of the change points found
    # so far, down to every row.
    while width > 1:
        stride = max(1, width // REFINE_FACTOR)
        bounds = around(found[1], REACH * width, stride)
        found = _optimal_splits(sums, squares, bounds, max_segments, min_size)
        width = stride
    # A change point moved in the last round may have a better place just beyond its reach:
    # search the rows around it again while that lowers some split's cost (ties move nothing).
    for _ in range(POLISH_ROUNDS):
        polished = _optimal_splits(
            sums, squares, around(found[1], REACH, 1), max_segments, min_size
        )
        if not np.any(polished[0] < found[0]):
            break
        found = polished
    return found


def find_change_points(
    values: np.ndarray,
    *,
    max_segments: int = 6,
    min_size: int = 2,
    penalty: float | None = None,
    min_shift: float = 0.0,
    exact: bool | None = None,
) -> list[int]:
    """Row indices where a new segment starts (sorted, never 0), for rows of ``values``.

    Each column is scaled by its robust noise scale, then for every number of segments
    k = 1..max_segments the least-squares optimal split (segments of at least ``min_size`` rows)
    is found; the k kept minimises cost + penalty * (k - 1). The default penalty is BIC's
    for a Gaussian mean shift with known variance: each change point costs (d + 1) * log(n)
    (d new means and one location). With ``min_shift``, a split is kept only if at every change
    point some column's mean moves by at least that much (in the input's units): a statistically
    clear but tiny shift (weights of 1.00 -> 1.02 measured with almost no noise) is no stage.
    ``exact`` (default: up to ``EXACT_ROWS`` rows) searches every row boundary at O(n^2) cost;
    otherwise the grid search described in the module's docstring is used, which misses a
    change point only when a segment shorter than about n / GRID_CELLS rows hides it.
    """
    values = np.asarray(values, dtype=np.float64)
    if values.ndim == 1:
        values = values[:, None]
    n, dims = values.shape
    if n < 2 * min_size or max_segments < 2:
        return []
    if penalty is None:
        penalty = (dims + 1) * np.log(n)
    if exact is None:
        exact = n <= EXACT_ROWS
    scaled = (values - values.mean(axis=0)) / noise_scale(values)
    max_segments = min(max_segments, n // min_size)
    costs, splits = _search(scaled, max_segments, min_size, exact)

    scores = costs + penalty * np.arange(max_segments)
    for segments in np.argsort(scores, kind="stable"):
        if segments == 0 or not np.isfinite(scores[segments]):
            return []
        if _shifts_enough(values, splits[segments], min_shift):
            return splits[segments]
    return []


def _shifts_enough(values: np.ndarray, change_points: list[int], min_shift: float) -> bool:
    bounds = [0, *change_points, len(values)]
    means = [values[a:b].mean(axis=0) for a, b in itertools.pairwise(bounds)]
    return all(
        np.max(np.abs(after - before)) >= min_shift for before, after in itertools.pairwise(means)
    )
