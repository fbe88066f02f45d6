"""DirectLiNGAM (Shimizu et al. 2011) with lingam's `pwling` measure, vectorised.

Gives the same causal order as `lingam.DirectLiNGAM()` with its defaults and the same adjacency
matrix (adaptive lasso, BIC) to rounding, much faster:

* Ordering search. lingam evaluates, for every candidate root i and every other variable j, four
  entropies with Python-level numpy calls. Here each iteration computes the entropy of every
  standardised variable once and of every pairwise residual ``r_{i|j}`` once (the score of i uses
  ``r_{i|j}`` and ``r_{j|i}``, the score of j the same two), all pairs at a time in float32 with
  torch. A float32 decision is accepted only where a rounding-error bound proves that float64
  would pick the same root; otherwise the candidates it cannot separate are re-scored in float64
  on the pairs whose contribution is not provably zero (`n_float64_rescores_` counts how often).
* Adjacency. The adaptive lasso of every row needs only second moments: one Gram matrix of the
  standardised data serves all rows (sklearn's `lars_path_gram`, the same LARS path that
  `LassoLarsIC` runs), instead of re-standardising the whole data set for every row.
  `rows=` restricts the regression to the rows a caller needs (the trainer needs the reward row).
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator, Sequence
from typing import TYPE_CHECKING

import numpy as np
import scipy.linalg
import torch
from sklearn.linear_model import lars_path_gram

if TYPE_CHECKING:
    from lingam.bootstrap import BootstrapResult

# Constants of the maximum-entropy approximation (Hyvärinen 1998), as in lingam.
_K1 = 79.047
_K2 = 7.4129
_GAMMA = 0.37457
_GAUSSIAN_ENTROPY = (1.0 + math.log(2.0 * math.pi)) / 2.0
_EPS32 = float(np.finfo(np.float32).eps)
_LOG2 = math.log(2.0)

# Elements per float32 block of residuals: large enough to amortise torch's per-op overhead, small
# enough for the three work buffers to stay in the L2 caches.
_BLOCK_ELEMENTS = 1 << 18


@contextlib.contextmanager
def torch_threads(n_threads: int | None) -> Iterator[None]:
    """Run a block with `n_threads` torch intra-op threads (None: unchanged)."""
    if n_threads is None:
        yield
        return
    previous = torch.get_num_threads()
    torch.set_num_threads(n_threads)
    try:
        yield
    finally:
        torch.set_num_threads(previous)


class DegenerateDataError(ValueError):
    """The data cannot be fitted: NaN/inf, a constant column, or a column that is an exact linear
    function of others (its residual variance vanishes during the ordering search). `columns`
    names the offending columns where there are some."""

    def __init__(self, message: str, columns: Sequence[int] = ()) -> None:
        super().__init__(message)
        self.columns = tuple(int(c) for c in columns)


class DirectLiNGAM:
    """Linear non-Gaussian acyclic model, estimated by DirectLiNGAM.

    Parameters
    ----------
    prior_knowledge : array (n_features, n_features), optional
        lingam's encoding: ``prior_knowledge[i, j] == 0`` means x_j has no directed path to x_i,
        ``1`` means it has one, ``-1`` unknown. Applied strictly, as lingam's default does.
    rows : sequence of int, optional
        Estimate only these rows of the adjacency matrix (the others are NaN); default all.
    precision : "auto" or "float64"
        "auto" scores pairs in float32 and falls back to float64 where the float32 margin is too
        thin to trust; "float64" scores everything in float64 (slower, for checking).
    n_threads : int, optional
        torch intra-op threads during the fit (restored afterwards); None keeps torch's setting.
        Default 1: the work comes in L2-sized blocks, where a second thread's synchronisation
        costs more than it brings (measured 2x slower with 2 threads on the 2-core dev machine).

    Attributes
    ----------
    causal_order_ : list of int
    adjacency_matrix_ : array (n_features, n_features); ``B[i, j]`` is the effect of x_j on x_i.
    estimated_rows_ : list of int, the rows of ``adjacency_matrix_`` that were estimated.
    n_float64_rescores_ : int, ordering iterations whose float32 decision needed a float64 check.
    """

    def __init__(
        self,
        prior_knowledge: np.ndarray | None = None,
        rows: Sequence[int] | None = None,
        precision: str = "auto",
        n_threads: int | None = 1,
    ) -> None:
        if precision not in ("auto", "float64"):
            raise ValueError(f"precision must be 'auto' or 'float64', not {precision!r}")
        self.prior_knowledge = prior_knowledge
        self.rows = rows
        self.precision = precision
        self.n_threads = n_threads

    def fit(self, X: np.ndarray) -> DirectLiNGAM:
        X = validated_data(X)
        n_features = X.shape[1]
        prior = _prior_knowledge_matrix(self.prior_knowledge, n_features)
        rows = list(range(n_features)) if self.rows is None else [int(r) for r in self.rows]
        if any(not 0 <= r < n_features for r in rows):
            raise ValueError(f"rows must lie in [0, {n_features}), got {rows}")

        with torch_threads(self.n_threads):
            self.causal_order_, self.n_float64_rescores_ = _causal_order(
                X, prior, use_float32=self.precision == "auto"
            )
        self.adjacency_matrix_ = adaptive_lasso_adjacency(X, self.causal_order_, rows, prior)
        self.estimated_rows_ = sorted(set(rows))
        return self

    def bootstrap(
        self,
        X: np.ndarray,
        n_sampling: int,
        random_state: int | np.random.RandomState | None = None,
    ) -> BootstrapResult:
        """lingam's `DirectLiNGAM.bootstrap`: fit each of `n_sampling` resamples of the rows of
        `X` (drawn with replacement by `sklearn.utils.resample`, as lingam draws them: with
        `random_state=None` from NumPy's global state, so for the same state the resamples are
        lingam's own) and collect adjacency matrices and total effects in lingam's
        `BootstrapResult` (`get_probabilities`, `get_causal_direction_counts`, ...).

        Shared across resamples: the validation of `X`, and total effects from one matrix
        inverse, ``(I - B)^-1 - I``, instead of lingam's enumeration of every path (exponential
        in the number of variables). With `rows=`, the total effects are NaN (they need every
        row). After the call the estimator holds the last resample's fit, as lingam's does.
        """
        from lingam.bootstrap import BootstrapResult
        from sklearn.utils import check_random_state, resample

        X = validated_data(X)
        if isinstance(n_sampling, bool) or not isinstance(n_sampling, (int, np.integer)):
            raise ValueError("n_sampling must be an integer greater than 0.")
        if n_sampling <= 0:
            raise ValueError("n_sampling must be an integer greater than 0.")
        generator = check_random_state(random_state)
        n_samples, n_features = X.shape
        index = np.arange(n_samples)
        adjacency = np.zeros((n_sampling, n_features, n_features))
        total_effects = np.zeros((n_sampling, n_features, n_features))
        resampled_indices = []
        for i in range(n_sampling):
            rows = resample(index, random_state=generator)
            self.fit(X[rows])
            adjacency[i] = self.adjacency_matrix_
            total_effects[i] = _total_effects(self.adjacency_matrix_)
            resampled_indices.append(rows)
        return BootstrapResult(adjacency, total_effects, resampled_indices=resampled_indices)


def _total_effects(adjacency: np.ndarray) -> np.ndarray:
    """T[to, from]: the sum over every directed path from `from` to `to` of the product of its
    edges, i.e. (I - B)^-1 - I for a DAG's B; NaN where a row was not estimated."""
    if np.isnan(adjacency).any():
        return np.full(adjacency.shape, np.nan)
    identity = np.eye(len(adjacency))
    total = np.linalg.solve(identity - adjacency, identity) - identity
    np.fill_diagonal(total, 0.0)
    return total


def validated_data(X: np.ndarray) -> np.ndarray:
    X = np.asarray(X, dtype=np.float64)
    if X.ndim != 2:
        raise ValueError(f"X must be 2-D (n_samples, n_features), got shape {X.shape}")
    n_samples, n_features = X.shape
    if n_samples < 3 or n_samples <= n_features:
        raise DegenerateDataError(
            f"need more samples than features, got {n_samples} samples for {n_features} features"
        )
    bad = np.flatnonzero(~np.isfinite(X).all(axis=0))
    if bad.size:
        raise DegenerateDataError(f"columns {bad.tolist()} contain NaN or inf", bad)
    constant = np.flatnonzero(constant_columns(X))
    if constant.size:
        raise DegenerateDataError(
            f"columns {constant.tolist()} are constant; drop them first "
            "(cac_explain.causal.causal_weights does so and reports them)",
            constant,
        )
    return X


def constant_columns(X: np.ndarray) -> np.ndarray:
    """Boolean mask of columns whose values do not vary. Judged on the range, not on the standard
    deviation: a constant column's std comes out as 0 or 1e-17 depending on memory layout."""
    X = np.asarray(X, dtype=np.float64)
    spread = X.max(axis=0) - X.min(axis=0)
    return spread <= 1e-12 * np.maximum(1.0, np.abs(X).max(axis=0))


def _prior_knowledge_matrix(prior_knowledge: np.ndarray | None, n: int) -> np.ndarray | None:
    if prior_knowledge is None:
        return None
    prior = np.asarray(prior_knowledge, dtype=np.float64)
    if prior.shape != (n, n):
        raise ValueError(f"prior_knowledge must have shape ({n}, {n}), got {prior.shape}")
    if not np.isin(prior, (-1.0, 0.0, 1.0)).all():
        raise ValueError("prior_knowledge entries must be -1 (unknown), 0 (no path) or 1 (path)")
    return prior


def _precedence_pairs(prior: np.ndarray) -> np.ndarray:
    """(earlier, later) pairs that the prior knowledge forces on the order, as lingam has them."""
    path = np.argwhere(prior == 1)  # [i, j]: x_j reaches x_i, so j comes first
    no_path = np.argwhere(prior == 0)  # [i, j]: x_j does not reach x_i, so i comes first
    if len(path):
        both = np.concatenate([path, path[:, ::-1]])
        pairs, counts = np.unique(both, axis=0, return_counts=True)
        if (counts > 1).any():
            raise ValueError(
                "prior_knowledge contains inconsistencies at "
                f"{pairs[counts > 1].tolist()}: a path in both directions"
            )
    # "no path either way" between two variables constrains nothing.
    no_path_set = {tuple(p) for p in no_path.tolist()}
    one_way = [p for p in no_path_set if (p[1], p[0]) not in no_path_set]
    earlier_later = [(j, i) for i, j in path.tolist()] + [(i, j) for i, j in one_way]
    if not earlier_later:
        return np.empty((0, 2), dtype=int)
    return np.unique(np.array(earlier_later, dtype=int), axis=0)


def _causal_order(
    X: np.ndarray, prior: np.ndarray | None, use_float32: bool
) -> tuple[list[int], int]:
    # Columns are kept standardised (row-major, one variable per row): regression on and
    # standardisation of a column commute with lingam's raw-scale bookkeeping up to rounding.
    residuals = ((X - X.mean(axis=0)) / X.std(axis=0)).T.copy()
    remaining = list(range(X.shape[1]))
    precedence = _precedence_pairs(prior) if prior is not None else np.empty((0, 2), dtype=int)
    order: list[int] = []
    rescores = 0
    workspace = _Workspace(*X.shape[::-1]) if use_float32 else None
    while remaining:
        blocked = set(precedence[:, 1].tolist())
        candidates = [i for i in remaining if i not in blocked]
        if len(candidates) == 1 or len(remaining) == 1:
            root = candidates[0]
        else:
            root, rescored = _search_root(residuals, remaining, candidates, workspace)
            rescores += rescored
        order.append(root)
        remaining.remove(root)
        if remaining:
            _regress_out(residuals, remaining, root)
        precedence = precedence[precedence[:, 0] != root]
    return order, rescores


def _regress_out(residuals: np.ndarray, remaining: list[int], root: int) -> None:
    x_root = residuals[root]
    rest = residuals[remaining]
    coefficients = rest @ x_root / x_root.size  # x_root has unit variance and zero mean
    rest -= coefficients[:, None] * x_root[None, :]
    rest -= rest.mean(axis=1, keepdims=True)
    std = rest.std(axis=1)
    vanished = std <= 1e-10
    if vanished.any():
        names = [remaining[k] for k in np.flatnonzero(vanished)]
        raise DegenerateDataError(
            f"columns {names} are (almost) exact linear functions of other columns", names
        )
    residuals[remaining] = rest / std[:, None]


def _entropy(mean_log_cosh: np.ndarray, mean_u_gauss: np.ndarray) -> np.ndarray:
    return _GAUSSIAN_ENTROPY - _K1 * (mean_log_cosh - _GAMMA) ** 2 - _K2 * mean_u_gauss**2


def _moments_float64(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Means over the last axis of log(cosh(u)) and u * exp(-u^2 / 2), in float64."""
    a = np.abs(u)
    log_cosh = a + np.log1p(np.exp(-2.0 * a)) - _LOG2
    return log_cosh.mean(axis=-1), (u * np.exp(-0.5 * u * u)).mean(axis=-1)


class _Workspace:
    """float32 scratch buffers reused across the iterations of one fit: allocating ~1 MB tensors
    anew for every block costs page faults that take longer than the arithmetic."""

    def __init__(self, n_features: int, n_samples: int) -> None:
        self.block = max(1, _BLOCK_ELEMENTS // (n_features * n_samples))
        size = min(self.block, n_features) * n_features * n_samples
        self.buffers = [torch.empty(size, dtype=torch.float32) for _ in range(3)]

    def views(self, shape: tuple[int, int, int]) -> list[torch.Tensor]:
        count = shape[0] * shape[1] * shape[2]
        return [buffer[:count].view(shape) for buffer in self.buffers]


def _pair_moments_float32(
    x: np.ndarray, corr: np.ndarray, scale: np.ndarray, workspace: _Workspace
) -> tuple[np.ndarray, np.ndarray]:
    """Moments of every standardised residual r_i|j = (x_i - corr_ij x_j) * scale_ij, as (m, m)
    arrays indexed [i, j], in float32 with blocks of j broadcast against all i (no gathers)."""
    m, n = x.shape
    data = torch.from_numpy(x.astype(np.float32))
    coef = torch.from_numpy((corr * scale).T.astype(np.float32))  # [j, i]
    scl = torch.from_numpy(scale.T.astype(np.float32))
    # exp(+-u) stays a normal float32 for |u| < 87, and a standardised u has |u| <= sqrt(n - 1).
    # Below that, log(e^u + e^-u) is the cheapest exact-enough log(cosh(u)) (torch's cosh and
    # log1p are several times slower than its exp and log).
    stable_log_cosh = n > 7000
    log_cosh = torch.empty(m, m, dtype=torch.float32)
    u_gauss = torch.empty(m, m, dtype=torch.float32)
    for start in range(0, m, workspace.block):
        stop = min(start + workspace.block, m)
        u, a, b = workspace.views((stop - start, m, n))
        torch.mul(data[None, :, :], scl[start:stop, :, None], out=u)
        u.addcmul_(coef[start:stop, :, None], data[start:stop, None, :], value=-1.0)
        if stable_log_cosh:  # |u| + log1p(exp(-2|u|))
            torch.abs(u, out=b)
            torch.mul(b, -2.0, out=a).exp_().log1p_().add_(b)
        else:
            torch.exp(u, out=a)
            torch.reciprocal(a, out=b)
            a.add_(b).log_()
        torch.mean(a, dim=2, out=log_cosh[start:stop])
        torch.mul(u, u, out=a).mul_(-0.5).exp_().mul_(u)
        torch.mean(a, dim=2, out=u_gauss[start:stop])
    return log_cosh.T.double().numpy() - _LOG2, u_gauss.T.double().numpy()


def _search_root(
    residuals: np.ndarray,
    remaining: list[int],
    candidates: list[int],
    workspace: _Workspace | None,
) -> tuple[int, int]:
    """The candidate whose residuals look most independent (lingam's `pwling` score), and whether
    float64 re-scoring was needed to be sure of it."""
    idx = np.asarray(remaining)
    m = len(idx)
    x = residuals[idx]
    n = x.shape[1]
    corr = x @ x.T / n
    marginal = _entropy(*_moments_float64(x))

    is_candidate = np.isin(idx, candidates)
    residual_var = 1.0 - corr * corr
    np.fill_diagonal(residual_var, 1.0)
    collinear_pairs = np.argwhere(np.triu(residual_var < 1e-10, 1))
    if len(collinear_pairs):
        later = sorted({int(idx[j]) for _, j in collinear_pairs})
        raise DegenerateDataError(
            f"columns {later} are (almost) exact linear functions of other columns", later
        )
    scale = 1.0 / np.sqrt(np.maximum(residual_var, 1e-300))
    np.fill_diagonal(scale, 0.0)  # r_i|i is not used; a zero scale keeps it finite

    pos = np.flatnonzero(is_candidate)
    if workspace is None:
        every_pair = ~np.eye(m, dtype=bool)[pos]
        scores = _scores_float64(x, corr, scale, marginal, pos, every_pair)
        return int(idx[pos[int(np.argmin(scores))]]), 0

    log_cosh, u_gauss = _pair_moments_float32(x, corr, scale, workspace)
    pair_entropy = _entropy(log_cosh, u_gauss)
    coef = np.abs(corr)

    # Rounding-error bound of each float32 entropy. Inputs carry a few ulps, scaled up by
    # 1/std(residual) through cancellation; the elementwise functions are 1-Lipschitz in u on the
    # values that enter (|tanh| <= 1, |(1-u^2) exp(-u^2/2)| <= 1) and add a few ulps of |u| + 1;
    # summation adds (log2 n) ulps; both moments are means of values bounded by mean|u| <= 1.
    moment_error = _EPS32 * (4.0 * ((1.0 + coef) * scale + 1.0) + 8.0 + math.log2(n) + 4.0)
    entropy_error = (
        2.0 * _K1 * np.abs(log_cosh - _GAMMA) * moment_error
        + 2.0 * _K2 * np.abs(u_gauss) * moment_error
        + (_K1 + _K2) * moment_error**2
    )

    # diff[i, j] = H(x_j) + H(r_i|j) - H(x_i) - H(r_j|i): the difference of mutual informations.
    diff = marginal[None, :] + pair_entropy - marginal[:, None] - pair_entropy.T
    diff_error = entropy_error + entropy_error.T + 1e-12  # the float64 marginals add ~1e-13
    np.fill_diagonal(diff, np.inf)  # min(0, inf)^2 == 0: a variable does not score against itself
    d, e = diff[pos], diff_error[pos]
    score = (np.minimum(d, 0.0) ** 2).sum(axis=1)
    # The true score lies in [low, high]: min(0, .)^2 is non-increasing.
    low = (np.minimum(d + e, 0.0) ** 2).sum(axis=1)
    high = (np.minimum(d - e, 0.0) ** 2).sum(axis=1)

    best = int(np.argmin(score))
    contenders = np.flatnonzero(low <= high[best])
    if len(contenders) == 1:
        return int(idx[pos[best]]), 0
    # Re-score the contenders in float64, on the pairs whose contribution is not certainly zero.
    # Ties go to the lowest column index, as in lingam (argmax of the first maximum).
    uncertain = (d - e)[contenders] <= 0.0
    scores = _scores_float64(x, corr, scale, marginal, pos[contenders], uncertain)
    return int(idx[pos[contenders[int(np.argmin(scores))]]]), 1


def _scores_float64(
    x: np.ndarray,
    corr: np.ndarray,
    scale: np.ndarray,
    marginal: np.ndarray,
    rows: np.ndarray,
    needed: np.ndarray,
) -> np.ndarray:
    """lingam's score sum_j min(0, diff_ij)^2 in float64 for the variables at positions `rows`,
    evaluating only the pairs marked in `needed` (rows x m); the others contribute zero."""
    scores = np.zeros(len(rows))
    for k, i in enumerate(rows):
        others = np.flatnonzero(needed[k])
        if others.size == 0:
            continue
        c, s = corr[i, others][:, None], scale[i, others][:, None]
        r_ij = (x[i][None, :] - c * x[others]) * s
        r_ji = (x[others] - c * x[i][None, :]) * s
        diff = (
            marginal[others]
            + _entropy(*_moments_float64(r_ij))
            - marginal[i]
            - _entropy(*_moments_float64(r_ji))
        )
        scores[k] = (np.minimum(diff, 0.0) ** 2).sum()
    return scores


def adaptive_lasso_adjacency(
    X: np.ndarray, order: Sequence[int], rows: Sequence[int], prior: np.ndarray | None = None
) -> np.ndarray:
    """lingam's adjacency estimate for the given rows (others NaN): each variable regressed on its
    predecessors in `order` by adaptive lasso with BIC, then refitted by OLS on the kept ones."""
    X = np.asarray(X, dtype=np.float64)
    n, p = X.shape
    centered = X - X.mean(axis=0)
    cov = centered.T @ centered  # sums, as X^T X of the centred data
    std = np.sqrt(np.diag(cov) / n)
    std[std == 0.0] = 1.0  # StandardScaler's convention for constant columns
    gram = cov / np.outer(std, std)  # X_std^T X_std
    position = {v: k for k, v in enumerate(order)}

    B = np.full((p, p), np.nan)
    for target in rows:
        B[target] = 0.0
        predictors = list(order[: position[target]])
        if prior is not None:
            predictors = [q for q in predictors if prior[target, q] != 0]
        if not predictors:
            continue
        B[target, predictors] = _adaptive_lasso_row(centered, cov, gram, predictors, target)
    return B


def _adaptive_lasso_row(
    centered: np.ndarray, cov: np.ndarray, gram: np.ndarray, predictors: list[int], target: int
) -> np.ndarray:
    n = centered.shape[0]
    g = gram[np.ix_(predictors, predictors)]
    g_y = gram[predictors, target]
    yy = gram[target, target]

    ols = _solve_normal_equations(g, g_y)
    weight = np.abs(ols)
    g_w = g * np.outer(weight, weight)
    g_wy = g_y * weight
    _, _, path = lars_path_gram(
        g_wy, g_w, n_samples=n, method="lasso", alpha_min=0.0, eps=np.finfo(float).eps
    )
    # Residual sums of squares along the path, and the OLS noise variance (sklearn's LassoLarsIC).
    rss = yy - 2.0 * path.T @ g_wy + np.einsum("ik,ij,jk->k", path, g_w, path)
    rss_ols = yy - g_y @ ols
    noise_variance = rss_ols / (n - len(predictors) - 1)
    dof = (np.abs(path) > np.finfo(float).eps).sum(axis=0)
    bic = n * np.log(2 * np.pi * noise_variance) + rss / noise_variance + math.log(n) * dof
    kept = np.abs(path[:, int(np.argmin(bic))] * weight) > 0.0

    coef = np.zeros(len(predictors))
    if kept.any():
        kept_vars = np.asarray(predictors)[kept]
        # The returned coefficients come from the data, not the Gram matrix: observation columns
        # of a robot are nearly collinear, and normal equations would square their condition.
        q, r = np.linalg.qr(centered[:, kept_vars])
        coef[kept] = scipy.linalg.solve_triangular(r, q.T @ centered[:, target])
    return coef


def _solve_normal_equations(gram: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    try:
        factor = np.linalg.cholesky(gram)
    except np.linalg.LinAlgError:
        return np.linalg.lstsq(gram, rhs, rcond=None)[0]
    return np.linalg.solve(factor.T, np.linalg.solve(factor, rhs))
