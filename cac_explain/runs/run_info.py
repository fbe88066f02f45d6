"""``run.json``: what was trained, how, and with which software; written once, never changed."""

from __future__ import annotations

import importlib.metadata
import json
import os
import platform
from collections.abc import Callable, Mapping, Sequence
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from cac_explain.runs.errors import IncompleteRunError, RunStoreError
from cac_explain.runs.layout import FORMAT_VERSION, RUN_FILE
from cac_explain.runs.records import to_json_value

# Distributions whose versions decide whether a run can be reproduced.
RECORDED_DISTRIBUTIONS = (
    "torch",
    "numpy",
    "mujoco",
    "gymnasium",
    "metaworld",
    "lingam",
    "safetensors",
    "cac-explain",
)


def package_versions() -> dict[str, str | None]:
    """Installed versions (``None`` where a distribution is absent) and the Python version."""
    versions: dict[str, str | None] = {"python": platform.python_version()}
    for distribution in RECORDED_DISTRIBUTIONS:
        try:
            versions[distribution] = importlib.metadata.version(distribution)
        except importlib.metadata.PackageNotFoundError:
            versions[distribution] = None
    return versions


def machine_description() -> dict[str, Any]:
    """The CPU model, its logical CPU count and the OS, for the record of where a run trained."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as cpuinfo:
            models = [
                line.split(":", 1)[1].strip() for line in cpuinfo if line.startswith("model name")
            ]
        cpu = models[0] if models else cpu
    except OSError:
        pass
    return {"cpu": cpu, "logical_cpus": os.cpu_count(), "platform": platform.platform()}


def _dimension_names(kind: str, names: Sequence[str]) -> list[str]:
    names = list(names)
    if not all(isinstance(name, str) and name for name in names):
        raise ValueError(f"{kind} names must be non-empty strings, got {names}")
    if len(set(names)) != len(names):
        raise ValueError(f"{kind} names must be unique (they name DataFrame columns), got {names}")
    return names


def build_run_info(
    *,
    task_id: str,
    algo: str,
    config: Mapping[str, Any],
    seed: int,
    action_names: Sequence[str],
    observation_names: Sequence[str],
    reward_terms: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    actions = _dimension_names("action", action_names)
    if not actions:
        raise ValueError("a run needs at least one action name")
    extra = {} if reward_terms is None else {"reward_terms": to_json_value(dict(reward_terms))}
    return {
        "format_version": FORMAT_VERSION,
        "task_id": task_id,
        "algo": algo,
        "seed": int(seed),
        "config": to_json_value(dict(config)),
        "action_names": actions,
        "observation_names": _dimension_names("observation", observation_names),
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "versions": package_versions(),
        "machine": machine_description(),
        **extra,
    }


def encode_run_info(run_info: Mapping[str, Any]) -> bytes:
    return (json.dumps(run_info, indent=2, ensure_ascii=False, allow_nan=False) + "\n").encode()


def _is_name_list(value: Any) -> bool:
    return isinstance(value, list) and all(isinstance(name, str) and name for name in value)


# What each key of run.json must be for the readers; `format_version` is checked on its own.
_KEY_CHECKS: dict[str, tuple[str, Callable[[Any], bool]]] = {
    "task_id": ("a string", lambda value: isinstance(value, str)),
    "algo": ("a string", lambda value: isinstance(value, str)),
    "config": ("an object", lambda value: isinstance(value, dict)),
    "seed": ("an integer or null", lambda v: v is None or type(v) is int),
    "action_names": ("a non-empty list of names", lambda v: _is_name_list(v) and bool(v)),
    "observation_names": ("a list of names", _is_name_list),
    "created": ("a string or null", lambda value: value is None or isinstance(value, str)),
}


def _wrongly_typed_keys(run_info: Mapping[str, Any]) -> list[str]:
    return [
        f"{key} must be {kind}"
        for key, (kind, check) in _KEY_CHECKS.items()
        if key in run_info and not check(run_info[key])
    ]


def read_run_info(run_dir: Path) -> dict[str, Any]:
    """The parsed ``run.json`` of ``run_dir``; IncompleteRunError if it is missing or unreadable."""
    if not run_dir.is_dir():
        raise FileNotFoundError(f"{run_dir}: no such run directory")
    path = run_dir / RUN_FILE
    try:
        run_info = json.loads(path.read_bytes())
    except FileNotFoundError:
        runs = sorted(child.name for child in run_dir.iterdir() if (child / RUN_FILE).is_file())
        if runs:
            raise IncompleteRunError(
                f"{run_dir} is a folder of runs, not a run: name one of {', '.join(runs)}"
            ) from None
        raise IncompleteRunError(f"{path} is missing: not a run, or one being created") from None
    except ValueError as error:
        raise IncompleteRunError(f"{path} is not valid JSON: {error}") from error
    required = ("format_version", "task_id", "algo", "config", "action_names", "observation_names")
    missing = [key for key in required if not isinstance(run_info, dict) or key not in run_info]
    if missing:
        raise IncompleteRunError(f"{path} lacks {missing}")
    wrong = _wrongly_typed_keys(run_info)
    if wrong:
        # Valid JSON of the wrong shape (a hand-edited or foreign file) would otherwise fail far
        # from here, in whatever reads the field first (a server's run list, a DataFrame).
        raise IncompleteRunError(f"{path} has keys of the wrong type: {wrong}")
    version = run_info["format_version"]
    if not isinstance(version, int) or version > FORMAT_VERSION:
        raise RunStoreError(
            f"{path} has format version {version!r}; this cac-explain reads "
            f"versions up to {FORMAT_VERSION}"
        )
    return run_info


class RunInfoFields:
    """The fields of run.json as properties, for the reader (`Run`) and the writer (`RunWriter`),
    which both hold the file's contents as `run_info`."""

    run_info: dict[str, Any]

    @property
    def config(self) -> dict[str, Any]:
        """Every hyperparameter of the run (``run.json["config"]``)."""
        return self.run_info["config"]

    @property
    def reward_terms(self) -> dict[str, Any] | None:
        """The reward terms the run's task declares (`envs.RewardTerms`: names, combination,
        additive, source), which its causal steps fit beside the total; None where the task
        declares none or the run was written before terms were recorded."""
        terms = self.run_info.get("reward_terms")
        return terms if isinstance(terms, dict) else None

    @property
    def task_id(self) -> str:
        return self.run_info["task_id"]

    @property
    def algo(self) -> str:
        return self.run_info["algo"]

    @property
    def seed(self) -> int | None:
        return self.run_info.get("seed")

    @property
    def created(self) -> str | None:
        """When the run was started (ISO 8601, UTC)."""
        return self.run_info.get("created")

    @property
    def action_names(self) -> list[str]:
        return self.run_info["action_names"]

    @property
    def observation_names(self) -> list[str]:
        return self.run_info["observation_names"]
