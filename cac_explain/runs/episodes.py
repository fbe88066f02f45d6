"""Training episodes counted between evaluations: how the exploring policy fared at the steps
where the evaluated one was scored (the dashboard's timeline and `cac-explain compare` show
both)."""

from __future__ import annotations

import numpy as np
import pandas as pd


def episodes_between(episodes: pd.DataFrame, steps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(episodes ended, successes) after each of ``steps``'s predecessor up to it (the first from
    the run's start), from ``Run.training_episodes()``; ``steps`` ascending."""
    outcomes = episodes[["step", "episodes", "successes"]].to_numpy(dtype=np.int64).reshape(-1, 3)
    ended, succeeded = (np.concatenate([[0], np.cumsum(outcomes[:, i])]) for i in (1, 2))
    upto = np.searchsorted(outcomes[:, 0], np.asarray(steps), side="right")
    since = np.concatenate([[0], upto])[: len(upto)]
    return ended[upto] - ended[since], succeeded[upto] - succeeded[since]


def success_between(episodes: pd.DataFrame, steps: np.ndarray) -> np.ndarray:
    """The share of the training episodes after each of ``steps``'s predecessor up to it that
    succeeded; NaN where none ended."""
    ended, succeeded = episodes_between(episodes, steps)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(ended > 0, succeeded / np.maximum(ended, 1), np.nan)
