"""From a sweep command to its trials: tasks x algorithms x study points x seeds, validated.

Everything that can be wrong with a sweep (an unknown task, algorithm, study or TrainConfig
field) is found here, before Ray starts: a typo should not cost a cluster start-up.
"""

from __future__ import annotations

import dataclasses
import json
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from cac_explain.agents.algorithms import ALGORITHMS, algorithm_names
from cac_explain.causal import METHODS
from cac_explain.runs.config import PRESETS, TrainConfig, preset_config

# Paper G.2 (Fig. 5): N_c and I, both 5000 in Table 1, varied around that value.
NC_I_SAMPLES = (2500, 5000, 10000)
NC_I_INTERVALS = (2500, 5000, 10000)
# "ace" is the official ACE code's computation, which TrainConfig selects by causal_prior="raw";
# the G.2 ablation compares causal discovery methods under the same prior.
_NOT_DISCOVERY_METHODS = ("ace",)


@dataclass(frozen=True)
class Variant:
    """One point of a study: a short label for trial ids and the TrainConfig fields it sets."""

    label: str
    overrides: dict[str, Any]


def _nc_i() -> list[Variant]:
    return [
        Variant(
            f"nc{samples}-i{interval}", {"causal_samples": samples, "causal_interval": interval}
        )
        for samples in NC_I_SAMPLES
        for interval in NC_I_INTERVALS
    ]


def _causal_method() -> list[Variant]:
    # From METHODS at run time: a method added to cac_explain.causal joins the ablation.
    return [
        Variant(method, {"causal_method": method})
        for method in METHODS
        if method not in _NOT_DISCOVERY_METHODS
    ]


STUDIES: dict[str, Callable[[], list[Variant]]] = {"nc-i": _nc_i, "causal-method": _causal_method}


def study_variants(study: str | None) -> list[Variant]:
    """The study's points; one empty point (the plain grid) without a study."""
    if study is None:
        return [Variant("", {})]
    if study not in STUDIES:
        raise ValueError(f"unknown study {study!r}; choose from {sorted(STUDIES)}")
    return STUDIES[study]()


@dataclass(frozen=True)
class TrialSpec:
    """One trial: what to train and where, relative to the sweep directory."""

    trial_id: str
    task_id: str
    algo: str
    seed: int
    preset: str
    # Every TrainConfig field the trial sets beyond its preset (the sweep's and the study's).
    overrides: dict[str, Any]

    @property
    def run_dir(self) -> str:
        return self.trial_id

    def config(self) -> TrainConfig:
        return preset_config(
            self.preset,
            task_id=self.task_id,
            algo=self.algo,
            seed=self.seed,
            **self.overrides,
        )

    def manifest_entry(self) -> dict[str, Any]:
        return {
            "trial_id": self.trial_id,
            "task_id": self.task_id,
            "algo": self.algo,
            "seed": self.seed,
            "preset": self.preset,
            "overrides": self.overrides,
            "total_steps": self.config().total_steps,
            "run_dir": self.run_dir,
        }


def parse_set(assignments: Sequence[str]) -> dict[str, Any]:
    """``--set key=value`` pairs as TrainConfig overrides; ``agent.name=value`` sets an agent
    field. Values are JSON where they parse (``32``, ``[64,64]``, ``false``), else strings."""
    overrides: dict[str, Any] = {}
    for assignment in assignments:
        key, equals, text = assignment.partition("=")
        if not equals or not key:
            raise ValueError(f"--set takes key=value, got {assignment!r}")
        try:
            value = json.loads(text)
        except ValueError:
            value = text
        if key.startswith("agent."):
            overrides.setdefault("agent", {})[key.removeprefix("agent.")] = value
        else:
            overrides[key] = value
    return overrides


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.+-]+", "-", text).strip("-")


# The grid's own axes; --set may not set them behind the grid's back.
_GRID_FIELDS = ("task_id", "algo", "seed", "preset")


def expand_grid(
    tasks: Sequence[str],
    algos: Sequence[str],
    seeds: Sequence[int],
    *,
    preset: str | Sequence[str] = "paper",
    overrides: Mapping[str, Any] | None = None,
    study: str | None = None,
) -> list[TrialSpec]:
    """Every trial of the grid, each one's TrainConfig built once to validate it. Several
    presets are one more axis of the grid (an A/B of backbones); trial ids then name the preset.

    Raises UnknownTaskError for an unknown task and ValueError for anything else invalid.
    """
    from cac_explain.envs import task_spec

    overrides = dict(overrides or {})
    if not tasks or not algos or not seeds:
        raise ValueError("a sweep needs at least one task, one algorithm and one seed")
    for name, values in (("task", tasks), ("algorithm", algos), ("seed", seeds)):
        if len(set(values)) != len(values):
            raise ValueError(f"a {name} is listed twice: {list(values)}")
    unknown_algos = [algo for algo in algos if algo not in ALGORITHMS]
    if unknown_algos:
        raise ValueError(f"unknown algorithms {unknown_algos}; choose from {algorithm_names()}")
    presets = [preset] if isinstance(preset, str) else list(preset)
    unknown_presets = [name for name in presets if name not in PRESETS]
    if unknown_presets or not presets or len(set(presets)) != len(presets):
        raise ValueError(f"presets {presets}: each once, from {sorted(PRESETS)}")
    fields = {field.name for field in dataclasses.fields(TrainConfig)}
    unknown_fields = sorted(set(overrides) - fields)
    if unknown_fields:
        raise ValueError(f"unknown TrainConfig fields {unknown_fields}; known: {sorted(fields)}")
    axes = sorted(set(overrides) & set(_GRID_FIELDS))
    if axes:
        raise ValueError(f"{axes} are the grid's own axes (--tasks, --algos, --seeds, --preset)")
    for task_id in tasks:
        task_spec(task_id)  # UnknownTaskError, with suggestions
    variants = study_variants(study)

    trials = []
    # Seeds outermost: a sweep stopped part-way has every variant at its first seeds rather
    # than all seeds of the first variants.
    for seed in seeds:
        for task_id in tasks:
            for algo in algos:
                # Study points vary only what an algorithm with `in_study` (CAC) applies in its
                # updates; the baselines (SAC, TD3) run once per task and seed, the study
                # figure's reference.
                points = variants if ALGORITHMS[algo].in_study else [Variant("", {})]
                for name in presets:
                    preset_label = name if len(presets) > 1 else ""
                    for point in points:
                        parts = [_slug(task_id), algo, preset_label, point.label, f"s{seed}"]
                        trial = TrialSpec(
                            trial_id="_".join(part for part in parts if part),
                            task_id=task_id,
                            algo=algo,
                            seed=int(seed),
                            preset=name,
                            overrides=_merge(overrides, point.overrides),
                        )
                        trial.config()  # ValueError now rather than in a worker
                        trials.append(trial)
    return trials


def _merge(base: Mapping[str, Any], extra: Mapping[str, Any]) -> dict[str, Any]:
    merged = dict(base)
    for key, value in extra.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = {**merged[key], **value}
        else:
            merged[key] = value
    return merged
