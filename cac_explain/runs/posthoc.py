"""Post hoc evaluations as a run stores them (`explain.posthoc` plays them): one JSON file per
checkpoint and protocol in `<run>/posthoc/`, with one row per episode; and beside them each
checkpoint's post hoc reward-term fit (`explain.term_fits`), protocol `terms`.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from cac_explain.runs.atomic import write_bytes
from cac_explain.runs.layout import POSTHOC_DIR, posthoc_path

# Bumped when what an episode computes changes: files of another version are run again.
POSTHOC_VERSION = 1
EPISODE_FIELDS = ("step", "protocol", "episode", "seed", "success", "return", "length")
CHECKPOINT_FIELDS = ("protocol", "step", "episodes", "successes", "mean_return")
# The protocol name of a checkpoint's reward-term fit on its own exploring transitions.
TERM_FITS = "terms"


def stored_evaluation(
    run_path: str | os.PathLike[str], protocol: str, step: int, episodes: int, seed: int
) -> dict[str, Any] | None:
    """The stored evaluation of checkpoint ``step`` under ``protocol`` with at least
    ``episodes`` episodes (and, for the stochastic protocol, noise seed ``seed``), or None:
    missing, torn or of other settings, so it is run again."""
    path = posthoc_path(Path(run_path), protocol, step)
    try:
        record = json.loads(path.read_text())
    except (FileNotFoundError, NotADirectoryError, ValueError):
        return None
    if not isinstance(record, dict):
        return None
    settings = record.get("settings", {})
    rows = record.get("episodes")
    if (
        record.get("step") != step
        or record.get("protocol") != protocol
        or record.get("version") != POSTHOC_VERSION
        or not isinstance(rows, list)
        or len(rows) < episodes
        or (protocol == "stochastic" and settings.get("seed") != seed)
    ):
        return None
    return record


def save_evaluation(run_path: str | os.PathLike[str], record: dict[str, Any]) -> Path:
    """Store a checkpoint's post hoc record (an evaluation or a term fit) in its run,
    atomically."""
    path = posthoc_path(Path(run_path), record["protocol"], record["step"])
    path.parent.mkdir(exist_ok=True)
    write_bytes(path, (json.dumps(record) + "\n").encode())
    return path


def stored_term_fit(
    run_path: str | os.PathLike[str], step: int, settings: dict[str, Any]
) -> dict[str, Any] | None:
    """The stored reward-term fit of checkpoint ``step`` made with ``settings`` (samples, seed,
    the causal step's), or None: missing, torn or of other settings, so it is run again."""
    path = posthoc_path(Path(run_path), TERM_FITS, step)
    try:
        record = json.loads(path.read_text())
    except (FileNotFoundError, NotADirectoryError, ValueError):
        return None
    if (
        not isinstance(record, dict)
        or record.get("version") != POSTHOC_VERSION
        or record.get("protocol") != TERM_FITS
        or record.get("step") != step
        or record.get("settings") != settings
        or not isinstance(record.get("fit"), dict)
    ):
        return None
    return record


def term_fit_records(run_path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """Every stored reward-term fit of a run, by step: its record (version, step, settings,
    reward_terms, fit). Torn or foreign files are skipped (they are simply run again)."""
    folder = Path(run_path) / POSTHOC_DIR
    records = []
    for path in sorted(folder.glob(f"{TERM_FITS}-*.json")) if folder.is_dir() else []:
        try:
            record = json.loads(path.read_text())
        except ValueError:
            continue
        if (
            isinstance(record, dict)
            and record.get("version") == POSTHOC_VERSION
            and record.get("protocol") == TERM_FITS
            and isinstance(record.get("fit"), dict)
        ):
            records.append(record)
    return sorted(records, key=lambda record: record["step"])


def evaluation_rows(run_path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """Every stored post hoc episode of a run: step, protocol, episode, seed, success, return,
    length. Torn or foreign files are skipped (they are simply run again)."""
    folder = Path(run_path) / POSTHOC_DIR
    if not folder.is_dir():
        return []
    rows = []
    for path in sorted(folder.glob("*.json")):
        try:
            record = json.loads(path.read_text())
        except ValueError:
            continue
        if not isinstance(record, dict) or record.get("version") != POSTHOC_VERSION:
            continue
        for row in record.get("episodes", []):
            rows.append({"step": record["step"], "protocol": record["protocol"], **row})
    return rows


def checkpoint_counts(episodes: pd.DataFrame) -> pd.DataFrame:
    """The episodes of `Run.posthoc_evaluations` counted per (protocol, checkpoint step): the
    episodes played, those that succeeded (NaN where an episode has no success signal: the task
    defines none) and their mean return, sorted by protocol and step. Every reader that says
    "k of n episodes succeeded" sums these columns."""
    if episodes.empty:
        return pd.DataFrame({name: [] for name in CHECKPOINT_FIELDS})
    grouped = episodes.groupby(["protocol", "step"], sort=True)
    successes = grouped["success"].agg(
        lambda s: np.nan if s.isna().any() else float(s.astype(bool).sum())
    )
    counts = pd.DataFrame({
        "episodes": grouped.size(), "successes": successes.astype(float),
        "mean_return": grouped["return"].mean().astype(float),
    }).reset_index()  # fmt: skip
    counts["step"] = counts["step"].astype("int64")
    return counts[list(CHECKPOINT_FIELDS)]
