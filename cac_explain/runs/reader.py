"""Reading a run, also while its trainer is still writing it: ``open_run`` and ``find_runs``."""

from __future__ import annotations

import functools
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pandas as pd

from cac_explain.runs.layout import RUN_FILE, STREAMS, policy_checkpoints, policy_path, stream_path
from cac_explain.runs.records import TRAIN_ACTION_FIELDS, CorruptLine, StreamTail
from cac_explain.runs.run_info import RunInfoFields, read_run_info

if TYPE_CHECKING:
    import torch

    from cac_explain.runs.config import ImportedRunConfig, TrainConfig

# Timeline fields that hold one value per named dimension; each becomes ``field[name]`` columns.
_BOUNDS = ("", "_lo", "_hi")  # a value and its bootstrap interval, where recorded
_ACTION_FIELDS = tuple(f"{key}{b}" for key in ("weights", "action_coefficients") for b in _BOUNDS)
_OBSERVATION_FIELDS = tuple(f"observation_coefficients{b}" for b in _BOUNDS)


# Record fields read by a frame of their own: the reward-term fits (`Run.term_weights`).
_OWN_FRAMES = ("terms",)


def _flatten(record: Mapping[str, Any], dimensions: Mapping[str, Sequence[str]]) -> dict[str, Any]:
    """One DataFrame row: per-dimension lists and dicts spread into ``field[key]`` columns."""
    row: dict[str, Any] = {}
    for key, value in record.items():
        if key in _OWN_FRAMES:
            continue
        names = dimensions.get(key)
        if names is not None and isinstance(value, list) and len(value) == len(names):
            row.update({f"{key}[{name}]": item for name, item in zip(names, value, strict=True)})
        elif isinstance(value, dict):
            row.update({f"{key}[{name}]": item for name, item in value.items()})
        else:
            row[key] = value
    return row


def _frame(
    records: Sequence[Mapping[str, Any]], dimensions: Mapping[str, Sequence[str]]
) -> pd.DataFrame:
    rows = [_flatten(record, dimensions) for record in records]
    frame = pd.DataFrame.from_records(rows) if rows else pd.DataFrame({"step": []})
    frame["step"] = frame["step"].astype("int64")
    dimension_columns = [f"{key}[{name}]" for key, names in dimensions.items() for name in names]
    for column in dimension_columns:
        if column in frame.columns:
            frame[column] = frame[column].astype("float64")
        elif not rows and column.startswith("weights["):
            frame[column] = pd.Series(dtype="float64")
    return frame


class Run(RunInfoFields):
    """A run directory as DataFrames and checkpoints; ``refresh()`` takes in what was appended.

    Corrupt complete lines in a stream are skipped and listed in ``warnings`` (``strict=True``
    raises CorruptRunError instead); a last line without its newline is an append in flight and
    is read on a later ``refresh()``.
    """

    def __init__(self, path: str | os.PathLike[str], *, strict: bool = False) -> None:
        self.path = Path(path)
        self.run_info: dict[str, Any] = read_run_info(self.path)
        self.strict = strict
        self._tails = {
            stream: StreamTail(
                stream,
                stream_path(self.path, stream),
                self.action_names,
                self.observation_names,
                strict=strict,
            )
            for stream in STREAMS
        }
        self._frames: dict[str, pd.DataFrame] = {}
        self.checkpoints: list[tuple[int, Path]] = []
        self.refresh()

    def __repr__(self) -> str:
        return f"Run({str(self.path)!r}, task_id={self.task_id!r}, algo={self.algo!r})"

    @functools.cached_property
    def contract(self) -> TrainConfig | ImportedRunConfig:
        """The run's typed configuration: the `TrainConfig` it trained with (for runs written
        before a field existed too: `from_dict` holds every legacy default), or for an import the
        `ImportedRunConfig` its importer wrote. Both answer `RunContract`'s questions."""
        from cac_explain.runs.config import ImportedRunConfig, TrainConfig

        if not self.trained_here:
            return ImportedRunConfig.from_dict(self.config, algo=self.algo)
        seed = self.seed if self.seed is not None else self.config.get("seed", 0)
        return TrainConfig.from_dict(
            {**self.config, "task_id": self.task_id, "algo": self.algo, "seed": seed}
        )

    @property
    def train_config(self) -> TrainConfig:
        """The `TrainConfig` of a run trained here; ValueError for an import, which has none."""
        from cac_explain.runs.config import TrainConfig

        contract = self.contract
        if not isinstance(contract, TrainConfig):
            raise ValueError(
                f"{self.path} was not trained here (algo {self.algo!r}): it has no training "
                "configuration"
            )
        return contract

    @property
    def trained_here(self) -> bool:
        """Whether our trainer wrote the run: its algorithm is a registered one
        (`agents/algorithms.py`); an importer names its own (``sb3-sac``, ``ace``)."""
        from cac_explain.agents.algorithms import ALGORITHMS

        return self.algo in ALGORITHMS

    def task_options(self, *, evaluation: bool = False) -> dict[str, Any]:
        """`envs.make` arguments of the task the run's policies act in, or are evaluated in with
        `evaluation`. ValueError for an import that recorded none (an ACE csv has no policies
        to replay)."""
        try:
            return self.contract.task_options(evaluation=evaluation)
        except ValueError as error:
            raise ValueError(f"{self.path}: {error}") from None

    @property
    def exploration_noise(self) -> float:
        """The action noise, in action units, of a policy without its own spread (TD3's): the
        run's own, the TD3 default for SAC and CAC, or the scale an importer recorded."""
        noise = self.contract.exploration_noise
        if noise is None:
            raise ValueError(f"{self.path} (algo {self.algo!r}) recorded no exploration noise")
        return float(noise)

    @property
    def provenance(self) -> str | None:
        """Where a run our trainer did not write came from, in words its importer chose (None
        for our own runs)."""
        return self.contract.provenance

    @property
    def step_unit(self) -> str:
        """What the run's steps count: environment steps, or for an imported dataset the
        transitions read (or the values of the column its windows were grouped by)."""
        return self.contract.step_unit

    @property
    def causal_interval(self) -> int | None:
        """Env steps between causal steps: the training config's, or the one an import recorded
        (ACE imports: the median spacing of its rows); None where neither says."""
        return self.contract.causal_interval

    @property
    def total_steps(self) -> int | None:
        """The run's planned budget of env steps (None for an import)."""
        return self.contract.total_steps

    @property
    def weights_applied(self) -> bool:
        """Whether the causal weights acted on the policy in training (our CAC runs, ACE's)."""
        return self.contract.weights_applied

    @property
    def warnings(self) -> list[CorruptLine]:
        """The corrupt lines skipped so far, in stream order."""
        return [line for tail in self._tails.values() for line in tail.corrupt_lines]

    def refresh(self) -> bool:
        """Read only what was appended since the last read; True if anything changed."""
        changed = False
        for stream, tail in self._tails.items():
            if tail.read_new():
                self._frames.pop(stream, None)
                changed = True
        checkpoints = policy_checkpoints(self.path)
        if checkpoints != self.checkpoints:
            self.checkpoints = checkpoints
            changed = True
        return changed

    def records(self, stream: str) -> list[dict[str, Any]]:
        """The raw records of "timeline", "eval" or "train", as written."""
        if stream not in self._tails:
            raise ValueError(f"unknown record stream {stream!r}; the streams are {STREAMS}")
        return list(self._tails[stream].records)

    def _cached_frame(self, stream: str, dimensions: Mapping[str, Sequence[str]]) -> pd.DataFrame:
        if stream not in self._frames:
            self._frames[stream] = _frame(self._tails[stream].records, dimensions)
        return self._frames[stream].copy()

    @property
    def timeline(self) -> pd.DataFrame:
        """One row per causal interval; per-dimension values in ``weights[<action>]``,
        ``action_coefficients[<action>]`` and ``observation_coefficients[<observation>]``."""
        dimensions = {key: self.action_names for key in _ACTION_FIELDS}
        dimensions.update({key: self.observation_names for key in _OBSERVATION_FIELDS})
        return self._cached_frame("timeline", dimensions)

    @property
    def metrics(self) -> pd.DataFrame:
        """Evaluation records, one row per evaluation; dict fields become ``field[key]``."""
        return self._cached_frame("eval", {})

    @property
    def train_scalars(self) -> pd.DataFrame:
        """Training scalars (losses, alpha, entropy, steps/s), one row per record; the
        per-dimension entropy and log std in ``entropy_per_dim[<action>]`` and
        ``log_std_per_dim[<action>]``."""
        return self._cached_frame("train", {key: self.action_names for key in TRAIN_ACTION_FIELDS})

    def training_episodes(self) -> pd.DataFrame:
        """The training episodes' outcomes, one row per train record that counts ended episodes
        with their success: ``step``, ``episodes`` (ended since the record before) and
        ``successes``. A record's ``episode_success`` is the mean over those episodes, whose
        number the difference of its running ``episodes`` counter and the record before's
        gives, so every training episode is counted once. Empty where no record counts
        successes (a suite without a success signal, or a run that logged no episodes)."""
        rows, ended_before = [], 0
        for record in self._tails["train"].records:
            ended = record.get("episodes")
            if not isinstance(ended, int) or isinstance(ended, bool):
                continue
            new, ended_before = ended - ended_before, ended
            rate = record.get("episode_success")
            if new > 0 and isinstance(rate, int | float) and 0.0 <= rate <= 1.0:
                rows.append((int(record["step"]), new, round(float(rate) * new)))
        return pd.DataFrame(rows, columns=["step", "episodes", "successes"], dtype="int64")

    @property
    def posthoc_evaluations(self) -> pd.DataFrame:
        """The post hoc evaluations stored in the run (`cac-explain evaluate`), one row per
        episode: step (the checkpoint's), protocol (``stochastic``: the policy's own sampling on
        the run's configuration; ``held-out``: the deterministic policy on configurations the
        run never trained on), episode, seed, success (None where the task has no success
        signal), return, length. Empty where none was run."""
        from cac_explain.runs.posthoc import EPISODE_FIELDS, evaluation_rows

        rows = evaluation_rows(self.path)
        frame = pd.DataFrame(rows, columns=list(EPISODE_FIELDS))
        return frame.sort_values(["protocol", "step", "episode"], ignore_index=True)

    @property
    def posthoc_checkpoints(self) -> pd.DataFrame:
        """The post hoc episodes counted per (protocol, checkpoint step): episodes, successes
        (NaN where the task has no success signal), mean_return (`runs.posthoc.
        checkpoint_counts`)."""
        from cac_explain.runs.posthoc import checkpoint_counts

        return checkpoint_counts(self.posthoc_evaluations)

    def timeline_long(self) -> pd.DataFrame:
        """The timeline with one row per (step, dimension): step, dimension, kind, weight,
        coefficient, and where the run recorded them the bootstrap interval of each
        (``weight_lo``, ``weight_hi``, ``coefficient_lo``, ``coefficient_hi``). Actions have
        both; observations only a coefficient (weight is NaN)."""

        def entry(record: Mapping[str, Any], key: str, i: int) -> float | None:
            values = record.get(key)
            return values[i] if values else None

        rows = []
        for record in self._tails["timeline"].records:
            step = record["step"]
            for i, name in enumerate(self.action_names):
                rows.append(
                    (
                        step,
                        name,
                        "action",
                        record["weights"][i],
                        *(entry(record, f"weights{b}", i) for b in _BOUNDS[1:]),
                        *(entry(record, f"action_coefficients{b}", i) for b in _BOUNDS),
                    )
                )
            for i in range(len(record.get("observation_coefficients") or [])):
                rows.append(
                    (
                        step,
                        self.observation_names[i],
                        "observation",
                        None,
                        None,
                        None,
                        *(entry(record, f"observation_coefficients{b}", i) for b in _BOUNDS),
                    )
                )
        columns = ["step", "dimension", "kind", "weight", "weight_lo", "weight_hi",
                   "coefficient", "coefficient_lo", "coefficient_hi"]  # fmt: skip
        frame = pd.DataFrame(rows, columns=columns)
        floats = {name: "float64" for name in columns[3:]}
        frame = frame.astype({"step": "int64", "kind": "category", **floats})
        # A run that recorded no intervals reads as it always did.
        bounds = [name for name in columns if name.endswith(("_lo", "_hi"))]
        return frame.drop(columns=[name for name in bounds if frame[name].isna().all()])

    @property
    def reward_terms(self) -> dict[str, Any] | None:
        """The reward terms the run's task declares (`envs.RewardTerms.to_record()`): run.json's,
        else those its post hoc fits used; None where it has neither."""
        from cac_explain.runs.posthoc import term_fit_records

        declared = super().reward_terms
        if declared is None and (fits := term_fit_records(self.path)):
            return fits[-1].get("reward_terms")
        return declared

    @property
    def term_weights(self) -> pd.DataFrame:
        """The causal weights of each reward term (`Run.reward_terms`), one row per (step, term,
        action dimension): weight, weight_lo, weight_hi, coefficient, coefficient_lo,
        coefficient_hi, the term's variance_share of the reward in the interval, the
        fallback_reason of a term that could not be fitted (its numbers then NaN) and the source:
        ``training`` (fitted on D_c at the run's own causal steps) or ``post hoc`` (on the
        checkpoint's own exploring transitions, `explain.term_fits`). Empty where neither was
        recorded."""
        columns = ["step", "term", "dimension", "weight", "weight_lo", "weight_hi",
                   "coefficient", "coefficient_lo", "coefficient_hi", "variance_share",
                   "fallback_reason", "source"]  # fmt: skip
        keys = ("weights", "weights_lo", "weights_hi", "action_coefficients",
                "action_coefficients_lo", "action_coefficients_hi")  # fmt: skip
        from cac_explain.runs.posthoc import term_fit_records

        fits = [(record, "training") for record in self._tails["timeline"].records]
        fits += [(stored["fit"] | {"step": stored["step"]}, "post hoc")
                 for stored in term_fit_records(self.path)]  # fmt: skip
        rows = []
        for record, source in fits:
            for term, fit in (record.get("terms") or {}).items():
                for i, name in enumerate(self.action_names):
                    values = [(fit.get(key) or [None] * (i + 1))[i] for key in keys]
                    rows.append((record["step"], term, name, *values, fit.get("variance_share"),
                                 fit.get("fallback_reason"), source))  # fmt: skip
        frame = pd.DataFrame(rows, columns=columns)
        floats = {name: "float64" for name in columns[3:10]}
        return frame.astype({"step": "int64", **floats})

    def nearest_checkpoint(self, step: int) -> tuple[int, Path] | None:
        """The policy checkpoint closest to ``step`` (the earlier one on a tie); None if none."""
        if not self.checkpoints:
            return None
        return min(self.checkpoints, key=lambda item: (abs(item[0] - step), item[0]))

    def checkpoint_for(self, step: int) -> int | None:
        """The policy that stands for `step` in explanations (a stage's filmstrip, the
        dashboard's scene): the latest checkpoint at or before it, a policy that existed then,
        else the first one; None without checkpoints."""
        steps = [s for s, _ in self.checkpoints]
        if not steps:
            return None
        earlier = [s for s in steps if s <= step]
        return max(earlier) if earlier else min(steps)

    def load_policy_tensors(self, step: int) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
        """The policy tensors saved at ``step`` and their header metadata."""
        path = policy_path(self.path, step)
        if not path.exists():
            steps = [s for s, _ in self.checkpoints]
            raise LookupError(f"{self.path} has no policy checkpoint at step {step} (has {steps})")
        # torch is imported here, not at the top: reading records (the server's start, the
        # exporters) should not pay for it.
        from cac_explain.runs.checkpoints import load_tensors

        return load_tensors(path)


def open_run(path: str | os.PathLike[str], *, strict: bool = False) -> Run:
    """Open the run in ``path`` (see ``Run``); IncompleteRunError if ``run.json`` is unusable."""
    return Run(path, strict=strict)


def find_runs(folder: str | os.PathLike[str]) -> list[Path]:
    """Every run directory (one holding ``run.json``) in or under ``folder``, sorted."""
    found = []
    for current, subfolders, files in os.walk(folder):
        if RUN_FILE in files:
            found.append(Path(current))
            subfolders.clear()  # a run's own folders hold checkpoints, not runs
        else:
            subfolders[:] = [name for name in subfolders if not name.startswith(".")]
    return sorted(found)


def open_runs(paths: Sequence[str | os.PathLike[str]]) -> list[Run]:
    """The runs that ``paths`` name, each a run directory or a folder searched for runs
    (`find_runs`), each run once. FileNotFoundError for a path that does not exist, ValueError
    for one that holds no run."""
    found: list[Path] = []
    for path in map(Path, paths):
        if not path.exists():
            raise FileNotFoundError(f"{path} does not exist")
        runs = [path] if (path / RUN_FILE).is_file() else find_runs(path)
        if not runs:
            raise ValueError(f"no runs in {path}")
        found.extend(runs)
    return [open_run(path) for path in dict.fromkeys(p.resolve() for p in found)]
