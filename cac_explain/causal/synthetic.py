"""Linear non-Gaussian structural equation models with known answers, for tests and benchmarks."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

NOISE_SHAPES = ("uniform", "laplace", "exponential", "student_t", "mixed")


@dataclass(frozen=True)
class LinearSEM:
    data: np.ndarray  # (n_samples, n_features)
    adjacency: np.ndarray  # B[i, j]: effect of x_j on x_i
    causal_order: list[int]


def random_linear_sem(
    n_features: int,
    n_samples: int,
    seed: int,
    noise: str = "uniform",
    edge_probability: float = 0.3,
) -> LinearSEM:
    """x = B x + e with a random DAG, |coefficients| in [0.5, 1.5] and independent non-Gaussian e,
    columns in a random permutation so the causal order is not the column order."""
    if noise not in NOISE_SHAPES:
        raise ValueError(f"noise must be one of {NOISE_SHAPES}, got {noise!r}")
    rng = np.random.default_rng(seed)
    lower = np.tril(rng.random((n_features, n_features)) < edge_probability, -1)
    weights = rng.uniform(0.5, 1.5, lower.shape) * rng.choice([-1.0, 1.0], lower.shape)
    b_sorted = np.where(lower, weights, 0.0)
    shapes = rng.choice(NOISE_SHAPES[:-1], n_features) if noise == "mixed" else [noise] * n_features
    noise_columns = [_noise(rng, shape, n_samples) for shape in shapes]
    e = np.column_stack(noise_columns) * rng.uniform(0.5, 1.5, n_features)
    x_sorted = np.linalg.solve(np.eye(n_features) - b_sorted, e.T).T

    permutation = rng.permutation(n_features)  # column permutation[k] holds sorted variable k
    inverse = np.argsort(permutation)
    data = np.empty_like(x_sorted)
    data[:, permutation] = x_sorted
    adjacency = b_sorted[np.ix_(inverse, inverse)]
    return LinearSEM(data=data, adjacency=adjacency, causal_order=[int(c) for c in permutation])


def _noise(rng: np.random.Generator, shape: str, n: int) -> np.ndarray:
    if shape == "uniform":
        return rng.uniform(-1.0, 1.0, n)
    if shape == "laplace":
        return rng.laplace(0.0, 1.0, n)
    if shape == "exponential":
        return rng.exponential(1.0, n) - 1.0
    return rng.standard_t(5, n)
