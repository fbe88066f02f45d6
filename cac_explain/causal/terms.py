"""Why a weight moves: the causal weights of each reward term, fitted beside the total's.

Where a task exposes the terms its reward is made of (Meta-World's ``grasp_reward`` and
``in_place_reward``; on hammer ``reward = (2 grasp_reward + 6 in_place_reward) * reward_quat``, so
terms multiply as well as add), one causal step also fits every term against the same states and
actions, with the total's method, prior and bootstrap, and shares with the total's fit what they
have in common:

* the design: the columns the total's fit kept (constant and collinear ones dropped as there),
  and of those the reward's parents: every kept column under the sink prior, the columns before
  the reward in the total's searched order under prior "order" (the term takes the reward's place
  in that order; no second search);
* the resamples: each bootstrap resample of the total (`BootstrapWeights.rows`) is refitted for
  the terms on exactly its rows, with that resample's own kept columns and order;
* the work: per sample (D_c or one resample) one Householder QR of the centred ``[X | Y]``
  (design and every term) gives the Gram matrix (``R^T R``) and ``Q^T y`` of every term. Each
  term's row is the total's estimator (lingam's adaptive lasso: OLS weights, the lasso path by
  LARS on the weighted Gram matrix, the point of least BIC as sklearn's `LassoLarsIC` has it,
  then the OLS refit on the kept predictors). The LARS paths of every term on every sample run
  together, one batched step for all (`_lasso_paths`: sklearn's `lars_path_gram` one problem at
  a time costs more than the rest of the term fits together). The refit is solved from the
  shared QR: with ``X = QR``, ``min |y - X_S b|`` is ``min |Q^T y - R_S b|``, a small
  least-squares problem per term, as well conditioned as a QR of ``X_S`` itself.

The total's prior "raw" (method "ace", ACE's lingam on the raw columns) and method "dagma" give
no term weights: their reward row comes out of a fit of the whole graph that a term could only
repeat, so `check_term_settings` refuses them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import scipy.linalg

from cac_explain.causal.direct_lingam import constant_columns
from cac_explain.causal.uncertainty import BootstrapWeights
from cac_explain.causal.weights import CausalWeights, ColumnLayout, weights_from_reward_row

TERM_METHODS = ("directlingam", "lingam")
TERM_PRIORS = ("sink", "order")

# sklearn's LARS constants (`_lars_path_solver`), so the paths break where its paths break.
_TINY32 = float(np.finfo(np.float32).tiny)
_EQUALITY_TOLERANCE = float(np.finfo(np.float32).eps)
_EPS = float(np.finfo(float).eps)
_MAX_ITER = 500


def offers_term_fits(method: str, prior: str) -> bool:
    """Whether a causal step with this method and prior fits reward terms (the trainer and the
    importers fit a task's declared terms only then; `check_term_settings` says why not)."""
    return prior in TERM_PRIORS and method in TERM_METHODS


def check_term_settings(method: str, prior: str) -> None:
    """Raise ValueError where reward-term weights are not offered (a configuration can call it
    before training starts; `causal_step_record` calls it before a step's work)."""
    if prior not in TERM_PRIORS:
        raise ValueError(
            f"reward-term weights need prior {' or '.join(map(repr, TERM_PRIORS))}, not "
            f"{prior!r}: under 'raw' the reward row is ACE's lingam fit of every raw column, "
            "with no design or order a term could share"
        )
    if method not in TERM_METHODS:
        raise ValueError(
            f"reward-term weights need method {' or '.join(map(repr, TERM_METHODS))}, not "
            f"{method!r}: its reward row comes out of a fit of the whole graph, which a term "
            "could only repeat"
        )


@dataclass(frozen=True)
class TermWeights:
    """One reward term's part of a causal step.

    `weights` and `action_coefficients` mean what the total's do: the term's adaptive-lasso row
    over the action columns (raw units of the term per unit of action), and
    ``weights_from_reward_row`` of it. `variance_share` is ``corr(term, reward)^2`` over D_c: the
    fraction of the reward's variance that a linear function of this term alone accounts for
    (``var(term) / var(reward)`` when the reward is the term plus parts uncorrelated with it). The
    shares of several terms need not sum to 1: correlated terms account for the same variance, and
    terms that multiply (hammer's ``reward_quat``) make the reward's variance no sum of theirs.
    The intervals are percentile intervals at the total's level over the total's resamples on
    which the term could be fitted; `n_failed_resamples` counts the others. A term that cannot be
    fitted at all has `fallback_reason` and no weights, coefficients or intervals; its variance
    share is kept where it is defined (0 for a constant term)."""

    name: str
    weights: np.ndarray | None
    action_coefficients: np.ndarray | None
    variance_share: float | None
    n_failed_resamples: int = 0
    weights_interval: tuple[np.ndarray, np.ndarray] | None = None
    action_coefficients_interval: tuple[np.ndarray, np.ndarray] | None = None
    variance_share_interval: tuple[float, float] | None = None
    fallback_reason: str | None = None

    @property
    def is_fallback(self) -> bool:
        return self.fallback_reason is not None

    def to_record(self) -> dict[str, Any]:
        """A JSON-serialisable dict, its keys named as the total's in the timeline record."""

        def listed(values: np.ndarray | None) -> list[float] | None:
            return None if values is None else [float(v) for v in values]

        record: dict[str, Any] = {
            "weights": listed(self.weights),
            "action_coefficients": listed(self.action_coefficients),
            "variance_share": self.variance_share,
        }
        for name, interval in (
            ("weights", self.weights_interval),
            ("action_coefficients", self.action_coefficients_interval),
        ):
            lo, hi = (None, None) if interval is None else interval
            record[f"{name}_lo"], record[f"{name}_hi"] = listed(lo), listed(hi)
        share_lo, share_hi = self.variance_share_interval or (None, None)
        record["variance_share_lo"], record["variance_share_hi"] = share_lo, share_hi
        record["n_failed_resamples"] = self.n_failed_resamples
        record["fallback_reason"] = self.fallback_reason
        return record


def term_weights(
    data: np.ndarray,
    layout: ColumnLayout,
    terms: Mapping[str, np.ndarray],
    total: CausalWeights,
    bootstrap: BootstrapWeights | None = None,
) -> list[TermWeights]:
    """Fit every term of `terms` (name -> one value per row of `data`) as the total was fitted.

    `total` is `causal_weights` of `data` and `bootstrap` (None: no intervals) its
    `bootstrap_causal_weights`; both must come from the same data, method and prior. A term
    that is NaN/inf or constant, or every term when the total itself fell back, gets a
    `fallback_reason` instead of an exception: training goes on without that term's weights."""
    data = np.asarray(data, dtype=np.float64)
    n = len(data)
    values: dict[str, np.ndarray] = {}
    for name, term in terms.items():
        if not isinstance(name, str) or not name:
            raise ValueError(f"reward-term names must be non-empty strings, got {name!r}")
        column = np.asarray(term, dtype=np.float64).reshape(-1)
        if column.shape != (n,):
            raise ValueError(f"reward term {name!r} has {column.size} values for {n} transitions")
        values[name] = column

    results: dict[str, TermWeights] = {}
    fitted: list[str] = []
    for name, column in values.items():
        bad = int((~np.isfinite(column)).sum())
        if bad:
            reason = f"{bad} of {n} values of the term are NaN or inf"
            results[name] = TermWeights(name, None, None, None, fallback_reason=reason)
        elif total.is_fallback:
            reason = f"no fit of the total to share ({total.fallback_reason})"
            results[name] = TermWeights(name, None, None, None, fallback_reason=reason)
        elif constant_columns(column[:, None])[0]:
            reason = "the term is constant over the sample"
            results[name] = TermWeights(name, None, None, 0.0, fallback_reason=reason)
        else:
            fitted.append(name)
    if not fitted:
        return [results[name] for name in values]

    # The terms as columns after the reward's, so one gather of a resample's rows serves all.
    combined = np.column_stack([data, *(values[name] for name in fitted)])
    samples = [_Sample.of(combined, list(range(len(fitted))), layout, total)]
    for rows, fit in zip(bootstrap.rows, bootstrap.fits, strict=True) if bootstrap else ():
        if fit.is_fallback:
            continue
        resample = combined[rows]
        constant = constant_columns(resample[:, layout.n_columns :])
        varying = [k for k in range(len(fitted)) if not constant[k]]
        if varying:
            samples.append(_Sample.of(resample, varying, layout, fit))
    fits = _fit_samples(samples, layout)

    point, resampled = fits[0], fits[1:]
    for k, name in enumerate(fitted):
        share = samples[0].shares[k]
        row, failure = point[k]
        if failure is not None:
            reason = f"the term's fit failed: {failure}"
            results[name] = TermWeights(name, None, None, share, fallback_reason=reason)
            continue
        result = TermWeights(name, weights_from_reward_row(row), row, share)
        if bootstrap is not None:
            draws = [
                (fit[position][0], sample.shares[position])
                for sample, fit in zip(samples[1:], resampled, strict=True)
                for position, term in enumerate(sample.terms)
                if term == k and fit[position][1] is None
            ]
            result = _with_intervals(result, draws, bootstrap)
        results[name] = result
    return [results[name] for name in values]


def _with_intervals(
    result: TermWeights, draws: list[tuple[np.ndarray, float]], bootstrap: BootstrapWeights
) -> TermWeights:
    """`result` with its intervals over the resamples' (row, variance share) draws."""
    result = replace(result, n_failed_resamples=bootstrap.n_resamples - len(draws))
    if not draws:
        return result
    coefficients = np.stack([row for row, _ in draws])
    weights = np.stack([weights_from_reward_row(row) for row in coefficients])
    share_lo, share_hi = _interval(np.array([share for _, share in draws]), bootstrap.level)
    return replace(
        result,
        weights_interval=_interval(weights, bootstrap.level),
        action_coefficients_interval=_interval(coefficients, bootstrap.level),
        variance_share_interval=(float(share_lo), float(share_hi)),
    )


def _interval(samples: np.ndarray, level: float) -> tuple[np.ndarray, np.ndarray]:
    """The percentile interval `BootstrapWeights.interval` gives the total, at the same level."""
    tail = 100 * (1 - level) / 2
    lo, hi = np.percentile(samples, [tail, 100 - tail], axis=0)
    return lo, hi


def _reward_predictors(fit: CausalWeights, layout: ColumnLayout) -> list[int]:
    """The reward's predictors in `fit`, in the order its own row was regressed on them."""
    if fit.causal_order is not None:
        return list(fit.causal_order[: fit.reward_position])
    dropped = set(fit.dropped_columns)
    return [c for c in range(layout.reward_column) if c not in dropped]


@dataclass(frozen=True)
class _Sample:
    """One sample (D_c or a resample) prepared for its terms' fits: the reward's predictors in
    the total's fit of it, and the shared factorisation of the centred [X | Y]."""

    n: int
    predictors: tuple[int, ...]
    terms: list[int]  # positions of its target columns among the fitted terms
    shares: dict[int, float]  # each term's variance share in this sample
    r: np.ndarray  # R of the QR of [X | Y]: R[:p, :p] the design's, R[:p, p:] Q^T Y
    gram: np.ndarray  # X^T X of the standardised predictors
    gram_y: np.ndarray  # (p, targets): their products with each standardised target
    yy: np.ndarray  # (targets,): each standardised target's own

    @classmethod
    def of(
        cls, sample: np.ndarray, terms: list[int], layout: ColumnLayout, fit: CausalWeights
    ) -> _Sample:
        predictors = _reward_predictors(fit, layout)
        targets = [layout.n_columns + k for k in terms]
        n, p = len(sample), len(predictors)
        block = sample[:, predictors + targets]
        block -= block.mean(axis=0)
        reward = sample[:, layout.reward_column] - sample[:, layout.reward_column].mean()
        # corr(term, reward)^2, from the centred columns at hand.
        products = block[:, p:].T @ reward
        spreads = (block[:, p:] ** 2).sum(axis=0) * (reward @ reward)
        shares = {k: float(products[i] ** 2 / spreads[i]) for i, k in enumerate(terms)}
        # Householder QR without forming Q; R^T R is the centred cross-product matrix.
        r = np.linalg.qr(block, mode="r")
        cross = r.T @ r
        sd = np.sqrt(np.diag(cross) / n)
        return cls(
            n=n,
            predictors=tuple(predictors),
            terms=terms,
            shares=shares,
            r=r,
            gram=cross[:p, :p] / np.outer(sd[:p], sd[:p]),
            gram_y=cross[:p, p:] / np.outer(sd[:p], sd[p:]),
            yy=np.diag(cross)[p:] / sd[p:] ** 2,
        )


def _fit_samples(
    samples: list[_Sample], layout: ColumnLayout
) -> list[list[tuple[np.ndarray, str | None]]]:
    """Per sample, per term of it: the action row and None, or zeros and why the fit failed.

    The supports of every (sample, term) problem with the same predictors and sample size are
    found together; each refit then uses its sample's shared R."""
    fits: list[list[tuple[np.ndarray, str | None]]] = [[] for _ in samples]
    groups: dict[tuple[tuple[int, ...], int], list[int]] = {}
    for i, sample in enumerate(samples):
        groups.setdefault((sample.predictors, sample.n), []).append(i)
    supports: dict[int, np.ndarray | str] = {}
    for (predictors, n), members in groups.items():
        if not predictors:  # the reward first in the order: its row, and each term's, is empty
            for i in members:
                supports[i] = np.zeros((len(samples[i].terms), 0), dtype=bool)
            continue
        gram = np.concatenate([np.repeat(samples[i].gram[None], len(samples[i].terms), 0)
                               for i in members])  # fmt: skip
        gram_y = np.concatenate([samples[i].gram_y.T for i in members])
        yy = np.concatenate([samples[i].yy for i in members])
        try:
            kept = _adaptive_lasso_supports(gram, gram_y, yy, n)
        except np.linalg.LinAlgError as error:
            for i in members:
                supports[i] = f"the lasso path failed: {error}"
            continue
        start = 0
        for i in members:
            supports[i] = kept[start : start + len(samples[i].terms)]
            start += len(samples[i].terms)

    for i, sample in enumerate(samples):
        support = supports[i]
        if isinstance(support, str):
            fits[i] = [(np.zeros(layout.n_actions), support)] * len(sample.terms)
            continue
        position = {column: k for k, column in enumerate(sample.predictors)}
        actions = [
            position.get(c) for c in range(layout.action_columns.start, layout.reward_column)
        ]
        p = len(sample.predictors)
        for t in range(len(sample.terms)):
            coefficients = np.zeros(p)
            kept = support[t]
            if kept.any():
                try:
                    # min |y - X_S b| = min |Q^T y - R_S b|: a (p x |S|) least-squares problem.
                    q_kept, r_kept = np.linalg.qr(sample.r[:p, :p][:, kept])
                    coefficients[kept] = scipy.linalg.solve_triangular(
                        r_kept, q_kept.T @ sample.r[:p, p + t]
                    )
                except (np.linalg.LinAlgError, ValueError) as error:
                    fits[i].append((np.zeros(layout.n_actions), f"the refit failed: {error}"))
                    continue
            row = np.array([0.0 if k is None else coefficients[k] for k in actions])
            if np.isfinite(row).all():
                fits[i].append((row, None))
            else:
                fits[i].append((np.zeros(layout.n_actions), "a non-finite row"))
    return fits


def _adaptive_lasso_supports(
    gram: np.ndarray, gram_y: np.ndarray, yy: np.ndarray, n: int
) -> np.ndarray:
    """Which predictors the adaptive lasso with BIC keeps, for P problems at once: `gram`
    (P, p, p) the standardised predictors' Gram matrices, `gram_y` (P, p) their products with
    each standardised target, `yy` (P,) the targets' own, `n` the samples of each.

    The total's estimator (`direct_lingam._adaptive_lasso_row`, lingam's): OLS weights ``|b|``,
    the lasso path of the weighted problem, the path point of least BIC with the OLS noise
    variance (sklearn's `LassoLarsIC`), and the predictors non-zero there."""
    ols = _solve_normal_equations(gram, gram_y)
    weight = np.abs(ols)
    g_w = gram * weight[:, :, None] * weight[:, None, :]
    g_wy = gram_y * weight
    path, counts = _lasso_paths(g_w, g_wy, n)
    rss = (
        yy[None, :]
        - 2.0 * np.einsum("kbi,bi->kb", path, g_wy)
        + np.einsum("kbi,bij,kbj->kb", path, g_w, path)
    )
    p = gram.shape[1]
    noise_variance = (yy - (gram_y * ols).sum(axis=1)) / (n - p - 1)
    dof = (np.abs(path) > _EPS).sum(axis=2)
    # An exact fit makes the noise variance 0 and BIC -inf or NaN; argmin then takes the first
    # such point, as the total's does.
    with np.errstate(divide="ignore", invalid="ignore"):
        bic = n * np.log(2 * np.pi * noise_variance) + rss / noise_variance + math.log(n) * dof
    on_path = np.arange(len(path))[:, None] <= counts[None, :]
    best = np.argmin(np.where(on_path, bic, np.inf), axis=0)
    return np.abs(path[best, np.arange(len(counts))] * weight) > 0.0


def _solve_normal_equations(gram: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """``gram b = rhs`` for each problem, by Cholesky where the Gram matrix allows it and by least
    squares where not, as the total's OLS weights are solved."""
    try:
        factor = np.linalg.cholesky(gram)
    except np.linalg.LinAlgError:
        return np.stack([_solve_one(g, y) for g, y in zip(gram, rhs, strict=True)])
    half = np.linalg.solve(factor, rhs[..., None])
    return np.linalg.solve(np.swapaxes(factor, 1, 2), half)[..., 0]


def _solve_one(gram: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """One problem's OLS weights, as `direct_lingam` solves the total's."""
    try:
        factor = np.linalg.cholesky(gram)
    except np.linalg.LinAlgError:
        return np.linalg.lstsq(gram, rhs, rcond=None)[0]
    return np.linalg.solve(factor.T, np.linalg.solve(factor, rhs))


def _lasso_paths(gram: np.ndarray, xy: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The lasso paths of P problems by LARS, all advanced together: `path[k, b]` is problem b's
    coefficients at its k-th breakpoint, for k up to `counts[b]`.

    The steps are those of sklearn's `lars_path_gram(method="lasso", alpha_min=0)`: the most
    correlated inactive predictor joins, the active ones move along their equiangular direction
    until another one's correlation catches up or an active coefficient reaches 0 (then it
    leaves, and the next step adds none), down to alpha = C / n at float32 epsilon; a path whose
    alpha rises again stops there (LARS's early stop). The correlations are updated as sklearn
    updates them (by the rounded change of each step; a leaving predictor's recomputed). Where
    sklearn updates a Cholesky factor of the active Gram matrix, each step here solves the active
    systems anew, one batched solve for all problems, which agrees to rounding; a leaving
    coefficient is set to exactly 0. A predictor whose Cholesky pivot would fall below 1e-7
    (degenerate with the active ones) never joins; sklearn lets such a predictor try again
    later. `tests/causal/test_term_weights.py` checks rows and intervals against the total's."""
    n_problems, p = xy.shape
    beta = np.zeros((n_problems, p))
    correlations = xy.copy()  # of the inactive predictors with the residual, kept as sklearn does
    active = np.zeros((n_problems, p), dtype=bool)
    usable = np.ones((n_problems, p), dtype=bool)
    sign = np.zeros((n_problems, p))
    just_dropped = np.zeros(n_problems, dtype=bool)
    previous_alpha = np.full(n_problems, np.inf)
    counts = np.zeros(n_problems, dtype=int)
    path = np.zeros((2 * p + 2, n_problems, p))
    running = np.arange(n_problems)
    for _ in range(_MAX_ITER):
        if not running.size:
            break
        g, act, correlation = gram[running], active[running], correlations[running]
        magnitude = np.where(usable[running] & ~act, np.abs(correlation), -1.0)
        entering = magnitude.argmax(axis=1)
        local = np.arange(len(running))
        c_max = np.maximum(magnitude[local, entering], 0.0)
        alpha = c_max / n
        finished = (alpha <= _EQUALITY_TOLERANCE) | (previous_alpha[running] < alpha)

        # The entering predictor joins (none after a drop); one solve per problem gives the new
        # active system's direction and, in a second column, its Cholesky pivot: the Schur
        # complement of the entering predictor is 1 / (G_AA^-1)_jj.
        moving = np.flatnonzero(~finished)
        joins = ~just_dropped[running[moving]]
        j = entering[moving]
        act[moving[joins], j[joins]] = True
        sign[running[moving[joins]], j[joins]] = np.sign(correlation[moving[joins], j[joins]])
        s = np.where(act[moving], sign[running[moving]], 0.0)
        rhs = np.zeros((len(moving), p, 2))
        rhs[:, :, 0] = s
        rhs[np.flatnonzero(joins), j[joins], 1] = 1.0
        solution = _solve_or_inf(_masked(g[moving], act[moving]), rhs)
        with np.errstate(divide="ignore", invalid="ignore"):
            pivot = 1.0 / solution[np.arange(len(moving)), j, 1]
            degenerate = joins & ~(np.maximum(np.sqrt(np.abs(pivot)), _EPS) >= 1e-7)
        # A degenerate join takes no step: its problem tries the next candidate next round.
        usable[running[moving[degenerate]], j[degenerate]] = False
        act[moving[degenerate], j[degenerate]] = False
        direction, s = solution[~degenerate, :, 0], s[~degenerate]
        moving = moving[~degenerate]
        stopped = [running[finished]]
        if moving.size:
            with np.errstate(divide="ignore", invalid="ignore"):
                scale = 1.0 / np.sqrt((direction * s).sum(axis=1))
            # An active system too ill-conditioned for a direction ends its path here (sklearn
            # regularises its Cholesky factor instead).
            ill = ~np.isfinite(scale)
            stopped.append(running[moving[ill]])
            moving, scale = moving[~ill], scale[~ill]
            direction = direction[~ill] * scale[:, None]
        if moving.size:
            index, act_m, c_m = running[moving], act[moving], correlation[moving]
            change = np.around(
                np.einsum("bij,bj->bi", g[moving], direction), np.finfo(float).precision
            )
            c, a = c_max[moving][:, None], scale[:, None]
            inactive = usable[index] & ~act_m
            with np.errstate(divide="ignore", invalid="ignore"):
                steps = np.stack([(c - c_m) / (a - change + _TINY32),
                                  (c + c_m) / (a + change + _TINY32)])  # fmt: skip
                gamma = np.where(inactive & (steps > 0), steps, np.inf).min(axis=(0, 2))
                to_zero = np.where(act_m, -beta[index] / (direction + _TINY32), np.inf)
            gamma = np.minimum(gamma, c_max[moving] / scale)
            to_zero = np.where(to_zero > 0, to_zero, np.inf)
            first_zero = to_zero.min(axis=1)
            drops = first_zero < gamma
            gamma = np.where(drops, first_zero, gamma)
            beta[index] += gamma[:, None] * np.where(act_m, direction, 0.0)
            correlations[index] -= gamma[:, None] * change
            leaving = act_m & drops[:, None] & (to_zero == first_zero[:, None])
            if leaving.any():
                # A leaving coefficient is 0, not the rounding residue of b + gamma u (sklearn
                # leaves one about 1 time in 10, and its BIC support then counts it as kept).
                b_leaving, j_leaving = np.nonzero(leaving)
                rows = index[b_leaving]
                beta[rows, j_leaving] = 0.0
                correlations[rows, j_leaving] = xy[rows, j_leaving] - np.einsum(
                    "bi,bi->b", gram[rows, j_leaving], beta[rows]
                )
            active[index] = act_m & ~leaving
            just_dropped[index] = drops
            previous_alpha[index] = alpha[moving]
            counts[index] += 1
            if counts.max() >= len(path):
                path = np.concatenate([path, np.zeros_like(path)])
            path[counts[index], index] = beta[index]
        running = np.setdiff1d(running, np.concatenate(stopped))
    return path[: counts.max() + 1], counts


def _solve_or_inf(matrices: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """``matrices[b] x = rhs[b]`` for every b; inf for a singular matrix (an entering predictor
    that duplicates active ones: the active systems before it were regular)."""
    try:
        return np.linalg.solve(matrices, rhs)
    except np.linalg.LinAlgError:
        solutions = np.full(rhs.shape, np.inf)
        for b, (matrix, right) in enumerate(zip(matrices, rhs, strict=True)):
            try:
                solutions[b] = np.linalg.solve(matrix, right)
            except np.linalg.LinAlgError:
                continue
        return solutions


def _masked(gram: np.ndarray, active: np.ndarray) -> np.ndarray:
    """Each problem's Gram matrix restricted to its active predictors, the identity elsewhere,
    so that one batched solve gives every active system's solution (0 off the active set)."""
    both = active[:, :, None] & active[:, None, :]
    masked = np.where(both, gram, 0.0)
    masked[:, np.arange(gram.shape[1]), np.arange(gram.shape[1])] += ~active
    return masked
