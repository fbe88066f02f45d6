"""A plain log of transitions as a run: the causal weights of every window of N_c transitions
in the data's order, as a training run's causal steps would have found them.

The weights need only (state, action, reward) in order, which every offline dataset and lab log
has; a log collected from a training run's replay buffer is itself a training timeline. The
file is a `.npz` (arrays), `.csv` or `.parquet` (columns), or a local Minari dataset:

* `.npz`: ``observations`` (N, d), ``actions`` (N, k), ``rewards`` (N,); optional reward terms
  ``term_<name>`` (N,). Read with ``allow_pickle=False``, whole.
* `.csv`, `.parquet`: one row per transition; observation columns ``obs_<name>``, action columns
  ``act_<name>``, a ``reward`` column; optional ``term_<name>`` columns. Read in chunks (a
  parquet file by row batches), so a file larger than memory is streamed.
* A Minari dataset (Farama's standard for offline RL data: its id in the local store,
  MINARI_DATASETS_PATH, or its folder; the ``[data]`` extra): episode by episode, each
  episode's first N of its N + 1 observations beside its N actions. Never downloaded.

Other names are given once (`Columns`, `--columns` on the command line); a file where two
conventions both match is refused, naming them. Each window of `window` transitions (the last
one may be shorter: its record says how many) is fitted by `causal.step.causal_step_record`,
the trainer's causal step, with the preset's method, prior and bootstrap, and stored at the
count of transitions read so far; or, with `group_by`, one window per value of that column (a
checkpoint or epoch id, increasing integers), stored at that value. Values that are not finite
refuse the file in one line; nothing is written unless the whole import succeeds (the run is
assembled in a staging folder and renamed into place).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from cac_explain.runs.config import ImportedRunConfig

SUFFIXES = (".npz", ".csv", ".parquet")
DEFAULT_WINDOW = 5000
_TERM_PREFIX = "term_"


class DatasetFormatError(ValueError):
    """The file cannot be read as a log of transitions (says which file and what is wrong)."""


@dataclass(frozen=True)
class Columns:
    """Where the fields are: `.npz` keys, or for tables the observation and action column
    prefixes and the reward column. None: found by convention."""

    observations: str | None = None
    actions: str | None = None
    rewards: str | None = None

    @classmethod
    def parse(cls, text: str | None) -> Columns:
        """``observations=obs,actions=act,rewards=r`` (the command line's `--columns`)."""
        if not text:
            return cls()
        values = {}
        for part in text.split(","):
            key, sep, value = part.partition("=")
            if not sep or key.strip() not in cls.__dataclass_fields__ or not value.strip():
                raise DatasetFormatError(
                    f"--columns takes FIELD=NAME pairs with FIELD one of "
                    f"{', '.join(cls.__dataclass_fields__)}; got {part!r}"
                )
            values[key.strip()] = value.strip()
        return cls(**values)


# Conventional names, per field: npz keys, and table column prefixes (obs, act) or names.
_NPZ_NAMES = {
    "observations": ("observations", "obs", "states"),
    "actions": ("actions", "action"),
    "rewards": ("rewards", "reward"),
}
_TABLE_NAMES = {
    "observations": ("obs_", "observation_", "state_"),
    "actions": ("act_", "action_"),
    "rewards": ("reward", "rewards"),
}


@dataclass(frozen=True)
class _Layout:
    """How a file's transitions are laid out, found once from its keys or columns."""

    observation_keys: tuple[str, ...]
    action_keys: tuple[str, ...]
    reward_key: str
    term_keys: tuple[str, ...]
    group_key: str | None

    @property
    def term_names(self) -> tuple[str, ...]:
        return tuple(key.removeprefix(_TERM_PREFIX) for key in self.term_keys)


def _one(path: Path, field: str, found: list[str], given: str | None) -> str | None:
    if given is not None:
        return given
    if len(found) > 1:
        raise DatasetFormatError(
            f"{path}: {field} could be {' or '.join(map(repr, found))}; say which with "
            f"--columns {field}=NAME"
        )
    return found[0] if found else None


def _table_layout(path: Path, names: Sequence[str], columns: Columns, group_by: str | None):
    prefixes: dict[str, str | None] = {}
    for field in ("observations", "actions"):
        candidates = [p for p in _TABLE_NAMES[field] if any(n.startswith(p) for n in names)]
        prefixes[field] = _one(path, field, candidates, getattr(columns, field))
    reward = _one(path, "rewards", [n for n in _TABLE_NAMES["rewards"] if n in names],
                  columns.rewards)  # fmt: skip
    if prefixes["observations"] is None or prefixes["actions"] is None or reward is None:
        raise DatasetFormatError(
            f"{path}: needs observation columns (obs_*), action columns (act_*) and a reward "
            f"column; it has {list(names)[:12]}"
        )
    observations = tuple(n for n in names if n.startswith(prefixes["observations"]))
    actions = tuple(n for n in names if n.startswith(prefixes["actions"]))
    terms = tuple(n for n in names if n.startswith(_TERM_PREFIX))
    if group_by is not None and group_by not in names:
        raise DatasetFormatError(f"{path}: no column {group_by!r} to group by")
    layout = _Layout(observations, actions, reward, terms, group_by)
    return (
        layout,
        [n.removeprefix(prefixes["observations"]) for n in observations],
        [n.removeprefix(prefixes["actions"]) for n in actions],
    )


def _npz_chunks(path: Path, columns: Columns, group_by: str | None):
    arrays = np.load(path, allow_pickle=False)
    keys = list(arrays.files)
    found = {
        field: _one(path, field, [k for k in names if k in keys], getattr(columns, field))
        for field, names in _NPZ_NAMES.items()
    }
    missing = [f for f in ("observations", "actions", "rewards") if found[f] is None]
    if missing:
        raise DatasetFormatError(f"{path}: no {', '.join(missing)} array; it has {keys}")
    data = {field: arrays[key] for field, key in found.items() if key is not None}
    for key in keys:
        if key.startswith(_TERM_PREFIX):
            data[key] = arrays[key]
    group = group_by
    if group is not None:
        if group not in keys:
            raise DatasetFormatError(f"{path}: no array {group!r} to group by")
        data[group] = arrays[group]
    obs, act = np.asarray(data["observations"]), np.asarray(data["actions"])
    if obs.ndim != 2 or act.ndim != 2:
        raise DatasetFormatError(
            f"{path}: observations and actions must be (N, d) arrays, got shapes "
            f"{obs.shape} and {act.shape}"
        )
    lengths = {name: len(values) for name, values in data.items()}
    if len(set(lengths.values())) != 1:
        raise DatasetFormatError(f"{path}: arrays of different lengths {lengths}")
    terms = tuple(k for k in keys if k.startswith(_TERM_PREFIX))
    layout = _Layout(
        tuple(f"observations[{i}]" for i in range(obs.shape[1])),
        tuple(f"actions[{i}]" for i in range(act.shape[1])),
        "rewards", terms, group,
    )  # fmt: skip
    table = {
        **{name: obs[:, i] for i, name in enumerate(layout.observation_keys)},
        **{name: act[:, i] for i, name in enumerate(layout.action_keys)},
        "rewards": np.asarray(data["rewards"]).reshape(-1),
        **{key: np.asarray(data[key]).reshape(-1) for key in terms},
        **({} if group is None else {group: np.asarray(data[group]).reshape(-1)}),
    }
    names = [str(i) for i in range(obs.shape[1])], [str(i) for i in range(act.shape[1])]
    return layout, *names, iter([pd.DataFrame(table)])


def _minari_chunks(folder: Path, columns: Columns, group_by: str | None):
    """A Minari dataset's folder (`_minari_folder`), episode by episode in its order: each
    episode's N + 1 observations aligned with its N actions (the observation each action was
    taken in). Opened as `minari.MinariDataset(<folder>/data)`: nothing is downloaded."""
    from cac_explain.extras import require

    require("data", "a Minari dataset")
    import minari

    source = str(folder)
    if group_by is not None or columns != Columns():
        raise DatasetFormatError(f"{source}: a Minari dataset has no columns to name or group by")
    try:
        dataset = minari.MinariDataset(folder / "data")
    except (FileNotFoundError, ValueError, OSError, KeyError) as error:
        raise DatasetFormatError(f"{source}: not a readable Minari dataset ({error})") from None
    first = next(iter(dataset.iterate_episodes([dataset.episode_indices[0]])))
    obs_dim, act_dim = _flat_width(source, first.observations), _flat_width(source, first.actions)
    layout = _Layout(
        tuple(f"observations[{i}]" for i in range(obs_dim)),
        tuple(f"actions[{i}]" for i in range(act_dim)),
        "rewards", (), None,
    )  # fmt: skip

    def episodes() -> Iterator[pd.DataFrame]:
        for episode in dataset.iterate_episodes():
            observations = np.asarray(episode.observations)[:-1]
            table = {
                **{name: observations[:, i] for i, name in enumerate(layout.observation_keys)},
                **{name: np.asarray(episode.actions)[:, i]
                   for i, name in enumerate(layout.action_keys)},
                "rewards": np.asarray(episode.rewards, dtype=np.float64),
            }  # fmt: skip
            yield pd.DataFrame(table)

    names = [str(i) for i in range(obs_dim)], [str(i) for i in range(act_dim)]
    return layout, *names, episodes()


def _flat_width(source: str, values: Any) -> int:
    array = np.asarray(values) if not isinstance(values, dict) else None
    if array is None or array.ndim != 2:
        raise DatasetFormatError(
            f"{source}: only flat (Box) observations and actions are read, not {type(values)}"
        )
    return array.shape[1]


def _chunks(
    path: Path, columns: Columns, group_by: str | None, chunk_rows: int
) -> tuple[_Layout, list[str], list[str], Iterator[pd.DataFrame | dict[str, np.ndarray]]]:
    """The file's layout, its observation and action names, and its rows in chunks."""
    suffix = path.suffix.lower()
    if suffix == ".npz":
        try:
            return _npz_chunks(path, columns, group_by)
        except DatasetFormatError:
            raise
        except (ValueError, OSError) as error:  # an object array asks for pickle: refused
            raise DatasetFormatError(f"{path}: {error}") from None
    if suffix == ".csv":
        names = list(pd.read_csv(path, nrows=0).columns)
        layout, obs_names, act_names = _table_layout(path, names, columns, group_by)
        return layout, obs_names, act_names, pd.read_csv(path, chunksize=chunk_rows)
    if suffix == ".parquet":
        import pyarrow.parquet as pq

        file = pq.ParquetFile(path)
        layout, obs_names, act_names = _table_layout(path, file.schema.names, columns, group_by)
        batches = (batch.to_pandas() for batch in file.iter_batches(batch_size=chunk_rows))
        return layout, obs_names, act_names, batches
    folder = _minari_folder(path)
    if folder is not None:
        return _minari_chunks(folder, columns, group_by)
    raise DatasetFormatError(
        f"{path}: a log of transitions is one of {', '.join(SUFFIXES)} or a Minari dataset"
    )


def _windows(
    path: Path, layout: _Layout, chunks: Iterator[pd.DataFrame], window: int
) -> Iterator[tuple[int, pd.DataFrame]]:
    """(step, rows) per window: consecutive `window` rows at the count read so far, or one per
    group value at that value."""
    pending: list[pd.DataFrame] = []
    held, read, last_group = 0, 0, None
    for chunk in chunks:
        _check_finite(path, layout, chunk, read)
        if layout.group_key is None:
            pending.append(chunk)
            held += len(chunk)
            read += len(chunk)
            while held >= window:
                rows = pd.concat(pending, ignore_index=True)
                end = read - held + window
                yield end, rows.iloc[:window]
                pending, held = [rows.iloc[window:]], held - window
            continue
        read += len(chunk)
        for value, rows in chunk.groupby(layout.group_key, sort=False):
            value = _group_step(path, layout.group_key, value)
            if last_group is not None and value < last_group:
                raise DatasetFormatError(
                    f"{path}: {layout.group_key} must increase through the file ({value} after "
                    f"{last_group})"
                )
            if last_group is not None and value != last_group:
                yield last_group, pd.concat(pending, ignore_index=True)
                pending = []
            pending.append(rows)
            last_group = value
    if pending and (layout.group_key is not None or held):
        yield (
            (last_group if layout.group_key is not None else read),
            pd.concat(pending, ignore_index=True),
        )


def _group_step(path: Path, key: str, value: Any) -> int:
    if isinstance(value, (bool, np.bool_)) or not float(value).is_integer():
        raise DatasetFormatError(f"{path}: {key} values must be whole numbers, got {value!r}")
    return int(value)


def _check_finite(path: Path, layout: _Layout, chunk: pd.DataFrame, offset: int) -> None:
    keys = [*layout.observation_keys, *layout.action_keys, layout.reward_key, *layout.term_keys]
    try:
        values = chunk[keys].to_numpy(dtype=np.float64, na_value=np.nan)
    except (ValueError, TypeError):
        raise DatasetFormatError(
            f"{path}: values that are not numbers in rows {offset}-{offset + len(chunk) - 1}"
        ) from None
    bad = ~np.isfinite(values)
    if bad.any():
        row, column = map(int, np.argwhere(bad)[0])
        raise DatasetFormatError(
            f"{path}: {int(bad.sum())} values are NaN, inf or empty, the first in row "
            f"{offset + row} column {keys[column]!r}"
        )


def import_dataset(
    source: str | os.PathLike[str],
    run_dir: str | os.PathLike[str],
    *,
    task_id: str | None = None,
    columns: Columns | None = None,
    window: int = DEFAULT_WINDOW,
    group_by: str | None = None,
    seed: int = 0,
    chunk_rows: int = 65_536,
    progress: Callable[[int], None] | None = None,
) -> Path:
    """Write the log of transitions in `source` as a new run in `run_dir` (which must not
    exist); returns it. `task_id` names the dimensions after the task's (its sizes must match);
    `window` is N_c; a table is read `chunk_rows` rows at a time; `progress(step)` is told after
    each window."""
    from cac_explain.causal.direct_lingam import torch_threads
    from cac_explain.causal.step import causal_step_record
    from cac_explain.runs import RunWriter
    from cac_explain.runs.atomic import discard_dir, replace_dir, staging_dir
    from cac_explain.runs.config import preset_config

    path, target = Path(source), Path(run_dir)
    if not path.is_file() and _minari_folder(source) is None:
        raise FileNotFoundError(f"{path}: no such file, nor a local Minari dataset")
    if target.exists():
        raise DatasetFormatError(f"{target} exists: import into a new run directory")
    if window < 2:
        raise DatasetFormatError(f"the window must hold at least 2 transitions, got {window}")
    layout, obs_names, act_names, chunks = _chunks(path, columns or Columns(), group_by, chunk_rows)
    obs_names, act_names = _dimension_names(task_id, obs_names, act_names)
    preset = preset_config("paper", task_id=task_id or "gym/Pendulum-v1", seed=seed)
    terms = layout.term_names
    kind = "a Minari dataset" if _minari_folder(source) else f"a {path.suffix} log of transitions"
    config = ImportedRunConfig(
        source=kind,
        provenance=f"imported from {kind}, {path.name}: causal weights of windows of "
        f"{window} transitions in the data's order"
        + (f", one per {group_by}" if group_by else "")
        + "; the data has no policy to replay",
        source_files=(path.name,),
        causal_interval=None if group_by else window,
        step_unit=f"{group_by} (the data's groups)"
        if group_by
        else "transitions (the data's order)",
        causal_samples=window,
        causal_method=preset.causal_method,
        causal_prior=preset.causal_prior,
        causal_bootstrap=preset.causal_bootstrap,
        causal_ci_level=preset.causal_ci_level,
    )
    declared = None
    if terms:
        declared = {
            "names": list(terms), "components": {name: name for name in terms},
            "combination": "as the data's producer made it (not declared in the file)",
            "additive": False, "source": path.name,
        }  # fmt: skip
    target.parent.mkdir(parents=True, exist_ok=True)
    staging = staging_dir(target)
    try:
        with (
            RunWriter.create(
                staging, task_id=task_id or "dataset/unknown", algo="dataset",
                config=config.to_dict(), seed=seed, action_names=act_names,
                observation_names=obs_names, reward_terms=declared,
            ) as writer,
            torch_threads(1),
        ):  # fmt: skip
            index = 0
            for step, rows in _windows(path, layout, chunks, window):
                values = rows[list(layout.term_keys)].to_numpy(dtype=np.float64)
                fields, _ = causal_step_record(
                    rows[list(layout.observation_keys)].to_numpy(dtype=np.float64),
                    rows[list(layout.action_keys)].to_numpy(dtype=np.float64),
                    rows[layout.reward_key].to_numpy(dtype=np.float64),
                    obs_names, method=preset.causal_method, prior=preset.causal_prior,
                    bootstrap=preset.causal_bootstrap, level=preset.causal_ci_level,
                    random_state=[seed, index],
                    terms={name: values[:, i] for i, name in enumerate(terms)} if terms else None,
                )  # fmt: skip
                writer.append_timeline({"step": step, "applied": False, **fields})
                index += 1
                if progress is not None:
                    progress(step)
            if index == 0:
                raise DatasetFormatError(f"{path}: no transitions")
        replace_dir(staging, target, keep_existing=False)
    except BaseException:
        discard_dir(staging)
        raise
    return target


def _minari_folder(source: str | os.PathLike[str]) -> Path | None:
    """The folder of the Minari dataset `source` names: a dataset folder itself (holding
    ``data/``), or a dataset id in Minari's local store (MINARI_DATASETS_PATH, else
    ~/.minari/datasets, as minari's `get_dataset_path` finds it); None otherwise."""
    path = Path(source)
    if (path / "data").is_dir():
        return path
    root = os.environ.get("MINARI_DATASETS_PATH") or Path.home() / ".minari" / "datasets"
    stored = Path(root) / str(source)
    return stored if not path.is_absolute() and (stored / "data").is_dir() else None


def _dimension_names(
    task_id: str | None, obs_names: list[str], act_names: list[str]
) -> tuple[list[str], list[str]]:
    """The task's names where one is given (its sizes must match the file's), else the file's
    column names where they are names, else ``observation i`` / ``action i``."""
    if task_id is not None:
        from cac_explain.envs import make

        task = make(task_id)
        try:
            names = list(task.observation_names), list(task.action_names)
        finally:
            task.close()
        if (len(names[0]), len(names[1])) != (len(obs_names), len(act_names)):
            raise DatasetFormatError(
                f"{task_id} has {len(names[0])} observation and {len(names[1])} action "
                f"dimensions; the file has {len(obs_names)} and {len(act_names)}"
            )
        return names
    if all(name.isdigit() for name in obs_names + act_names):
        return [f"observation {n}" for n in obs_names], [f"action {n}" for n in act_names]
    return obs_names, act_names
