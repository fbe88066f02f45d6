"""The sweep manifest (``sweep.json``): which run directories one sweep made, and their state.

``cac-explain sweep`` writes it; the dashboard reads it to group a sweep's runs. A trial's state is
derived from disk each time ``read_sweep`` is called, never stored as such:

* ``running``: some process holds the run's writer lock (``.writer.lock``);
* ``finished``: the run has a policy checkpoint at (or past) the trial's ``total_steps``;
* ``failed``: the sweep gave up on it and left ``.sweep/<trial_id>.json`` saying why;
* ``pending``: none of these (not started yet, or stopped part-way and waiting to be resumed).

Nothing here imports Ray or the trainer: the server imports this module.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path, PurePosixPath
from typing import Any

from cac_explain.runs.atomic import write_bytes
from cac_explain.runs.errors import RunStoreError
from cac_explain.runs.layout import (
    RUN_FILE,
    held_flock_inodes,
    policy_checkpoints,
    writer_lock_held,
)
from cac_explain.runs.records import to_json_value

SWEEP_FILE = "sweep.json"
SWEEP_FORMAT = "cac-explain/sweep"
SWEEP_FORMAT_VERSION = 1
# Hidden, so find_runs and find_sweeps never walk into it.
STATUS_DIR = ".sweep"
TRIAL_STATES = ("pending", "running", "finished", "failed")
# A trial id names its status file: plain characters, no leading dot.
_TRIAL_ID = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.=+-]*$")
_TRIAL_KEYS: dict[str, tuple[type, ...]] = {
    "trial_id": (str,),
    "task_id": (str,),
    "algo": (str,),
    "seed": (int,),
    "overrides": (dict,),
    "run_dir": (str,),
    "total_steps": (int,),
}


class SweepFormatError(RunStoreError):
    """``sweep.json`` is not valid JSON, not a sweep manifest, or of a newer format version."""


@dataclass(frozen=True)
class SweepTrial:
    """One run of a sweep; ``status`` is one of TRIAL_STATES, as found on disk when read."""

    trial_id: str
    task_id: str
    algo: str
    seed: int
    overrides: dict[str, Any]
    run_dir: Path
    total_steps: int
    status: str
    # The newest policy checkpoint's step (0 before the first).
    checkpoint_step: int
    # The sweep's summary of why the trial failed (its last error), for failed trials only.
    error: str | None


@dataclass(frozen=True)
class Sweep:
    """A sweep directory: its manifest with each trial's current state."""

    path: Path
    name: str
    created: str
    grid: dict[str, Any]
    trials: tuple[SweepTrial, ...]

    def counts(self) -> dict[str, int]:
        """Trials per state, every state present (zeros included)."""
        counts = dict.fromkeys(TRIAL_STATES, 0)
        for trial in self.trials:
            counts[trial.status] += 1
        return counts


def _check_trial(trial: Any, where: str) -> None:
    if not isinstance(trial, Mapping):
        raise SweepFormatError(f"{where}: a trial must be an object")
    for key, types in _TRIAL_KEYS.items():
        value = trial.get(key)
        # bool is an int subclass; a seed of `true` is a damaged file, not seed 1.
        if not isinstance(value, types) or isinstance(value, bool):
            raise SweepFormatError(f"{where}: {key} must be {types[0].__name__}, got {value!r}")
    if not _TRIAL_ID.match(trial["trial_id"]):
        raise SweepFormatError(f"{where}: trial_id {trial['trial_id']!r} is not a plain name")
    run_dir = PurePosixPath(trial["run_dir"])
    # A manifest may be foreign or hand-edited; its runs must stay inside the sweep directory.
    if run_dir.is_absolute() or ".." in run_dir.parts or not run_dir.parts:
        raise SweepFormatError(f"{where}: run_dir {trial['run_dir']!r} is not inside the sweep")


def write_sweep(
    folder: str | os.PathLike[str],
    *,
    name: str,
    grid: Mapping[str, Any],
    trials: Sequence[Mapping[str, Any]],
    created: str | None = None,
) -> Path:
    """Write ``folder/sweep.json`` atomically and return its path.

    ``grid`` is the command's grid (tasks, algos, seeds, overrides, ...); each trial has
    ``trial_id``, ``task_id``, ``algo``, ``seed``, ``overrides``, ``total_steps`` and ``run_dir``
    relative to ``folder``. ``created`` keeps the first writing's time when a sweep is re-run.
    """
    folder = Path(folder)
    plain_trials = [to_json_value(dict(trial)) for trial in trials]
    for index, trial in enumerate(plain_trials):
        _check_trial(trial, f"trial {index}")
    ids = [trial["trial_id"] for trial in plain_trials]
    if len(set(ids)) != len(ids):
        raise ValueError(f"trial ids must be unique, got {ids}")
    manifest = {
        "format": SWEEP_FORMAT,
        "format_version": SWEEP_FORMAT_VERSION,
        "name": name,
        "created": created or datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "grid": to_json_value(dict(grid)),
        "trials": plain_trials,
    }
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / SWEEP_FILE
    data = json.dumps(manifest, indent=1, ensure_ascii=False, allow_nan=False) + "\n"
    write_bytes(path, data.encode())
    return path


def _status_path(folder: Path, trial_id: str) -> Path:
    if not _TRIAL_ID.match(trial_id):
        raise ValueError(f"trial_id {trial_id!r} is not a plain name")
    return folder / STATUS_DIR / f"{trial_id}.json"


def mark_trial_failed(
    folder: str | os.PathLike[str], trial_id: str, error: str, attempts: int
) -> None:
    """Record that the sweep gave up on ``trial_id`` after ``attempts`` attempts."""
    path = _status_path(Path(folder), trial_id)
    path.parent.mkdir(exist_ok=True)
    record = {
        "state": "failed",
        "error": error,
        "attempts": attempts,
        "time": datetime.now(timezone.utc).isoformat(timespec="seconds"),
    }
    write_bytes(path, json.dumps(record).encode())


def clear_trial_status(folder: str | os.PathLike[str], trial_id: str) -> None:
    """Forget a recorded failure: the trial is being tried again."""
    _status_path(Path(folder), trial_id).unlink(missing_ok=True)


def _recorded_failure(folder: Path, trial_id: str) -> str | None:
    """The error of a recorded failure, or None; an unreadable record still means failed."""
    path = _status_path(folder, trial_id)
    try:
        record = json.loads(path.read_bytes())
    except FileNotFoundError:
        return None
    except ValueError:
        return f"(unreadable status file {path.name})"
    if not isinstance(record, dict) or record.get("state") != "failed":
        return None
    return str(record.get("error") or "")


def _trial(folder: Path, entry: Mapping[str, Any], held: set | None) -> SweepTrial:
    run_dir = folder / entry["run_dir"]
    checkpoints = policy_checkpoints(run_dir) if (run_dir / RUN_FILE).is_file() else []
    checkpoint_step = checkpoints[-1][0] if checkpoints else 0
    error = None
    if writer_lock_held(run_dir, held):
        status = "running"
    elif checkpoints and checkpoint_step >= entry["total_steps"]:
        status = "finished"
    else:
        error = _recorded_failure(folder, entry["trial_id"])
        status = "failed" if error is not None else "pending"
    return SweepTrial(
        trial_id=entry["trial_id"],
        task_id=entry["task_id"],
        algo=entry["algo"],
        seed=entry["seed"],
        overrides=dict(entry["overrides"]),
        run_dir=run_dir,
        total_steps=entry["total_steps"],
        status=status,
        checkpoint_step=checkpoint_step,
        error=error,
    )


def read_sweep(path: str | os.PathLike[str]) -> Sweep:
    """The sweep in ``path`` (its directory or its ``sweep.json``), trial states read from disk.

    FileNotFoundError without a ``sweep.json``; SweepFormatError when it is not a valid manifest.
    """
    path = Path(path)
    file = path if path.name == SWEEP_FILE and path.is_file() else path / SWEEP_FILE
    folder = file.parent.absolute()
    try:
        manifest = json.loads(file.read_bytes())
    except FileNotFoundError:
        raise FileNotFoundError(f"{file}: no sweep manifest") from None
    except ValueError as error:
        raise SweepFormatError(f"{file} is not valid JSON: {error}") from error
    if not isinstance(manifest, dict) or manifest.get("format") != SWEEP_FORMAT:
        raise SweepFormatError(f"{file} is not a {SWEEP_FORMAT} manifest")
    version = manifest.get("format_version")
    if type(version) is not int or version > SWEEP_FORMAT_VERSION:
        raise SweepFormatError(
            f"{file} has format version {version!r}; this cac-explain reads versions up to "
            f"{SWEEP_FORMAT_VERSION}"
        )
    trials = manifest.get("trials")
    if not isinstance(trials, list):
        raise SweepFormatError(f"{file}: trials must be a list")
    for index, trial in enumerate(trials):
        _check_trial(trial, f"{file} trial {index}")
    grid = manifest.get("grid")
    held = held_flock_inodes()
    return Sweep(
        path=folder,
        name=str(manifest.get("name") or folder.name),
        created=str(manifest.get("created") or ""),
        grid=grid if isinstance(grid, dict) else {},
        trials=tuple(_trial(folder, trial, held) for trial in trials),
    )


def find_sweeps(folder: str | os.PathLike[str]) -> list[Path]:
    """Every sweep directory (one holding ``sweep.json``) in or under ``folder``, sorted."""
    found = []
    for current, subfolders, files in os.walk(folder):
        if SWEEP_FILE in files:
            found.append(Path(current))
            subfolders.clear()  # a sweep's folders are its runs
        elif RUN_FILE in files:
            subfolders.clear()
        else:
            subfolders[:] = [name for name in subfolders if not name.startswith(".")]
    return sorted(found)
