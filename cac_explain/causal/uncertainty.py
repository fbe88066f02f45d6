"""How sure one causal step is: bootstrap intervals of its weights and reward-row coefficients,
and the reward row as standardized, de-collinearised effects a reader can compare.

A causal step sees N_c transitions; a second sample of the same policy would give other weights.
`bootstrap_causal_weights` refits the step on resamples of its rows (with replacement, the same
fit `causal_weights` runs) and reports percentile intervals. `grouped_effects` turns the raw
reward row into effects that mean something:

* standardized: ``beta * sd(x) / sd(r)``, the change of the reward, in its standard deviations,
  per standard deviation of the column, so columns in metres and in quaternion units compare;
* de-collinearised: a quantity and its previous frame (Meta-World's observation holds both) are
  nearly the same column, so their raw coefficients come in huge opposite pairs (+55 and -50).
  ``b_c x_t + b_p x_{t-1} = (b_c + b_p) m + (b_c - b_p) / 2 * d`` with the level
  ``m = (x_t + x_{t-1}) / 2`` and the change ``d = x_t - x_{t-1}``: one "level" and one "change"
  effect, each standardized by its own spread. Other columns that the data shows to be nearly
  collinear (|corr| above `COLLINEAR_CORRELATION`) are summed into one effect.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from cac_explain.causal.weights import CausalWeights, ColumnLayout, Method, causal_weights

PREVIOUS_PREFIX = "previous "
COLLINEAR_CORRELATION = 0.98


@dataclass(frozen=True)
class Effect:
    """One standardized effect on the reward, with its bootstrap interval (None without one)."""

    name: str
    kind: str  # "single", "level", "change" or "group"
    columns: tuple[int, ...]  # observation columns it is made of
    value: float
    lo: float | None = None
    hi: float | None = None

    def to_record(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "kind": self.kind,
            "columns": list(self.columns),
            "value": self.value,
            "lo": self.lo,
            "hi": self.hi,
        }


@dataclass(frozen=True)
class _Group:
    name: str
    kind: str
    columns: tuple[int, ...]
    # effect = sum_j coefficient_j * loadings_j  (loadings already carry sd(.)/sd(r))
    loadings: tuple[float, ...]


def _effect_groups(
    observations: np.ndarray, names: Sequence[str], reward_sd: float
) -> list[_Group]:
    sd = observations.std(axis=0)
    index = {name: i for i, name in enumerate(names)}
    used: set[int] = set()
    groups: list[_Group] = []
    for i, name in enumerate(names):
        previous = index.get(PREVIOUS_PREFIX + name)
        if previous is None or sd[i] == 0 or sd[previous] == 0:
            continue
        level_sd = (0.5 * (observations[:, i] + observations[:, previous])).std()
        change_sd = (observations[:, i] - observations[:, previous]).std()
        columns = (i, previous)
        groups.append(_Group(f"{name} (level)", "level", columns, (level_sd / reward_sd,) * 2))
        if change_sd > 0:
            half = 0.5 * change_sd / reward_sd
            groups.append(_Group(f"{name} (change)", "change", columns, (half, -half)))
        used.update(columns)
    rest = [i for i in range(len(names)) if i not in used and sd[i] > 0]
    if len(rest) > 1:
        correlation = np.corrcoef(observations[:, rest], rowvar=False)
        np.fill_diagonal(correlation, 0.0)
    for k, i in enumerate(rest):
        if i in used:
            continue
        members = [i]
        if len(rest) > 1:
            members += [
                rest[m]
                for m in np.flatnonzero(np.abs(correlation[k]) > COLLINEAR_CORRELATION)
                if rest[m] not in used and rest[m] != i
            ]
        used.update(members)
        loadings = tuple(float(sd[j] / reward_sd) for j in members)
        if len(members) == 1:
            groups.append(_Group(names[i], "single", (i,), loadings))
        else:
            label = " + ".join(names[j] for j in members)
            groups.append(_Group(f"{label} (collinear)", "group", tuple(members), loadings))
    return groups


def grouped_effects(
    observations: np.ndarray,
    rewards: np.ndarray,
    names: Sequence[str],
    coefficients: np.ndarray,
    resampled_coefficients: np.ndarray | None = None,
    level: float = 0.9,
) -> list[Effect]:
    """Standardized, de-collinearised effects of the observation columns on the reward.

    `coefficients`: the raw reward row over the observations; `resampled_coefficients` (B, n_obs)
    the same row of every bootstrap resample, which gives each effect its percentile interval.
    Columns that do not vary carry no effect and are left out."""
    observations = np.asarray(observations, dtype=np.float64)
    reward_sd = float(np.asarray(rewards, dtype=np.float64).std())
    if reward_sd == 0:
        return []
    tail = 100 * (1 - level) / 2
    effects = []
    for group in _effect_groups(observations, names, reward_sd):
        columns, loadings = list(group.columns), np.asarray(group.loadings)
        value = float(coefficients[columns] @ loadings)
        lo = hi = None
        if resampled_coefficients is not None and len(resampled_coefficients):
            samples = resampled_coefficients[:, columns] @ loadings
            lo, hi = (float(q) for q in np.percentile(samples, [tail, 100 - tail]))
        effects.append(Effect(group.name, group.kind, group.columns, value, lo, hi))
    return effects


@dataclass(frozen=True)
class BootstrapWeights:
    """Percentile intervals of one causal step over `n_resamples` refits of resampled rows."""

    level: float
    n_resamples: int
    n_failed: int  # resamples whose fit fell back to uniform weights (left out of the intervals)
    weights: np.ndarray  # (n_ok, n_actions)
    action_coefficients: np.ndarray  # (n_ok, n_actions)
    observation_coefficients: np.ndarray  # (n_ok, n_observations)
    # Every resample's row indices and the fit on them (fallbacks included), in the order drawn:
    # the reward-term fits (`causal.terms`) refit the same rows on the same columns and order.
    rows: tuple[np.ndarray, ...] = ()
    fits: tuple[CausalWeights, ...] = ()

    def interval(self, samples: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        tail = 100 * (1 - self.level) / 2
        if not len(samples):
            nan = np.full(samples.shape[1], np.nan)
            return nan, nan
        lo, hi = np.percentile(samples, [tail, 100 - tail], axis=0)
        return lo, hi

    def to_record(self) -> dict[str, Any]:
        """Timeline record fields: ``<field>_lo`` / ``<field>_hi`` per dimension, the level and
        the number of resamples."""
        record: dict[str, Any] = {
            "ci_level": self.level,
            "n_resamples": self.n_resamples,
            "n_failed_resamples": self.n_failed,
        }
        for name in ("weights", "action_coefficients", "observation_coefficients"):
            lo, hi = self.interval(getattr(self, name))
            record[f"{name}_lo"], record[f"{name}_hi"] = lo.tolist(), hi.tolist()
        return record


def bootstrap_causal_weights(
    data: np.ndarray,
    layout: ColumnLayout,
    n_resamples: int,
    *,
    method: Method = "directlingam",
    reward_as_sink: bool = False,
    level: float = 0.9,
    random_state: int | Sequence[int] | np.random.RandomState | None = None,
) -> BootstrapWeights:
    """Refit `causal_weights` on `n_resamples` resamples of the rows of `data` (drawn as
    `sklearn.utils.resample` draws, lingam's bootstrap's resampling)."""
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.utils import resample

    if n_resamples <= 0:
        raise ValueError(f"n_resamples must be positive, got {n_resamples}")
    if not 0 < level < 1:
        raise ValueError(f"level must lie in (0, 1), got {level}")
    generator = (
        random_state
        if isinstance(random_state, np.random.RandomState)
        else np.random.RandomState(random_state)
    )
    data = np.asarray(data, dtype=np.float64)
    index = np.arange(len(data))
    drawn: list[np.ndarray] = []
    every_fit: list[CausalWeights] = []
    for _ in range(n_resamples):
        rows = resample(index, random_state=generator)
        # A resample repeats rows, so LARS often stops early on exact fits: sklearn warns
        # each time, which would flood a training log; the fit is what it is either way.
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            fit = causal_weights(data[rows], layout, method=method, reward_as_sink=reward_as_sink)
        drawn.append(rows)
        every_fit.append(fit)
    fits = [fit for fit in every_fit if not fit.is_fallback]

    def stacked(name: str, width: int) -> np.ndarray:
        if not fits:
            return np.empty((0, width))
        return np.stack([getattr(fit, name) for fit in fits])

    return BootstrapWeights(
        level=level,
        n_resamples=n_resamples,
        n_failed=n_resamples - len(fits),
        weights=stacked("weights", layout.n_actions),
        action_coefficients=stacked("action_coefficients", layout.n_actions),
        observation_coefficients=stacked("observation_coefficients", layout.n_observations),
        rows=tuple(drawn),
        fits=tuple(every_fit),
    )
