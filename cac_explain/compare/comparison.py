"""Many runs side by side: learning curves per task and algorithm with bootstrap bands over seeds,
aggregate metrics over tasks (the paper's Fig. 4), and training compute time (Fig. 8).

Runs are grouped by task and by *variant*: the algorithm, plus every hyperparameter that differs
between the compared runs of that algorithm (so a causal-method or N_c/I ablation shows as
``cac (causal_method=dagma)`` next to ``cac (causal_method=directlingam)``). Seeds are what a
group averages over.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from cac_explain.compare.aggregates import (
    AGGREGATES,
    DEFAULT_CONFIDENCE,
    DEFAULT_REPS,
    MIN_SEEDS_FOR_CI,
    interval_estimates,
    seed_band,
)
from cac_explain.compare.seed_statistics import (
    DIFFERENCES,
    POWER,
    improvement_interval,
    seeds_needed_for,
)
from cac_explain.runs import Run, RunStoreError, find_runs, open_run
from cac_explain.runs.episodes import success_between

# Hyperparameters that name a run rather than a variant: they never split a group.
IDENTITY_KEYS = frozenset({"task_id", "algo", "seed", "total_steps", "device", "torch_threads"})
CURVE_METRICS = {
    "success_rate": "success rate",
    # The training episodes that succeeded since the evaluation before (`runs.episodes`).
    "training_success": "training-episode success",
    "mean_return": "return",
}
RATE_METRICS = ("success_rate", "training_success")
# The final score of a run averages its evaluations in the last 10% of its task's step budget,
# so one lucky evaluation does not decide a comparison.
FINAL_WINDOW = 0.1
METRIC_CHOICES = ("auto", "success_rate", "return")
TABLES = ("runs", "curves", "aggregates", "improvement", "seeds_needed", "compute_time")


class ComparisonError(ValueError):
    """The runs given cannot be compared (none found, or nothing in common)."""


@dataclass(frozen=True)
class RunEntry:
    run: Run
    variant: str

    @property
    def task_id(self) -> str:
        return self.run.task_id

    @property
    def label(self) -> str:
        return f"{self.task_id} {self.variant} seed {self.run.seed}"


@dataclass
class Comparison:
    """What ``compare_runs`` found; every table is a DataFrame ready to export."""

    # One row per run: run, task, variant, algo, seed, last step, each success signal, score.
    runs: pd.DataFrame
    curves: pd.DataFrame  # task, variant, metric, step, mean, low, high, n_seeds, interval
    aggregates: pd.DataFrame  # variant, metric, estimate, low, high, n_tasks, n_runs, interval
    improvement: pd.DataFrame  # variant_x, variant_y, probability P(X > Y), low, high, interval
    seeds_needed: pd.DataFrame  # per task and pair of variants: the power analysis
    compute_time: pd.DataFrame  # task, variant, n_runs, steps, wall and causal hours
    score_metric: str  # success_rate, or return (normalised by a fixed per-task reference)
    budget_steps: dict[str, int]  # per task: the step budget its final scores are taken at
    settings: dict[str, Any] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    # Where each row of ``runs`` was read from, row for row. Not a table: the exported tables
    # name a run by its place among the compared runs (``runs["run"]``), never by a local path.
    run_paths: list[Path] = field(default_factory=list)

    @property
    def variants(self) -> list[str]:
        return sorted(self.runs["variant"].unique())

    @property
    def tasks(self) -> list[str]:
        return sorted(self.runs["task_id"].unique())

    def summary_record(self) -> dict[str, Any]:
        """What was compared and how, without the tables (JSON-able)."""
        return {
            "score_metric": self.score_metric,
            "budget_steps": self.budget_steps,
            "settings": self.settings,
            "warnings": self.warnings,
            "tasks": self.tasks,
            "variants": self.variants,
        }

    def table_records(self, table: str) -> list[dict[str, Any]]:
        """One of TABLES as JSON-able rows, non-finite numbers as None."""
        if table not in TABLES:
            raise ValueError(f"a comparison table is one of {', '.join(TABLES)}; not {table!r}")
        return _records(getattr(self, table))

    def to_record(self) -> dict[str, Any]:
        """The summary and every table, JSON-able."""
        return {**self.summary_record(), **{t: self.table_records(t) for t in TABLES}}


def _records(frame: pd.DataFrame) -> list[dict[str, Any]]:
    rows = frame.to_dict(orient="records")
    return [
        {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in row.items()}
        for row in rows
    ]


# ------------------------------------------------------------------------------ gathering runs
def gather_runs(sources: Iterable[str | os.PathLike[str] | Run]) -> tuple[list[Run], list[str]]:
    """Every run in ``sources`` (runs, run directories, or folders searched for runs), each
    once; runs that cannot be opened are reported, not fatal."""
    runs: dict[Path, Run] = {}
    warnings: list[str] = []
    for source in sources:
        if isinstance(source, Run):
            runs.setdefault(source.path.resolve(), source)
            continue
        path = Path(source)
        if not path.exists():
            raise ComparisonError(f"{path} does not exist")
        for run_dir in find_runs(path):
            try:
                runs.setdefault(run_dir.resolve(), open_run(run_dir))
            except RunStoreError as error:
                shown = run_dir.relative_to(path) if run_dir != path else Path(run_dir.name)
                reason = str(error).replace(str(run_dir), str(shown))
                warnings.append(f"skipped {shown}: {reason}")
    if not runs:
        raise ComparisonError(
            "no runs found in " + ", ".join(str(s) for s in sources)
            + " (a run is a directory with run.json)"
        )  # fmt: skip
    return sorted(runs.values(), key=lambda run: str(run.path)), warnings


def _flat_config(config: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in config.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            flat.update(_flat_config(value, f"{name}."))
        else:
            flat[name] = tuple(value) if isinstance(value, list) else value
    return flat


def variant_labels(runs: Sequence[Run]) -> list[str]:
    """Per run its variant: the algorithm, and the hyperparameters in which runs of that
    algorithm on the same task differ. Settings that differ only between tasks (a task's own
    tuning) do not split a variant, so the variant stays one across the tasks it is compared on.
    Runs of different presets are named by the preset (it implies its other settings), plus
    what differs among the runs of one preset."""
    # Every setting of the typed contract, legacy defaults filled in (`Run.contract`), so a run
    # written before a field existed compares by the value it trained with.
    configs = [_flat_config(run.contract.to_dict()) for run in runs]
    # As for every setting: presets split an algorithm's variants only where its runs on one
    # task differ in preset.
    presets: dict[tuple[str, str], set[str | None]] = {}
    for run in runs:
        presets.setdefault((run.algo, run.task_id), set()).add(run.contract.preset)
    presets_differ = {run.algo: False for run in runs}
    for (algo, _), found in presets.items():
        presets_differ[algo] = presets_differ[algo] or len(found) > 1

    def family(run: Run) -> str:
        return str(run.contract.preset) if presets_differ[run.algo] else ""

    groups: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
    for run, config in zip(runs, configs, strict=True):
        groups.setdefault((run.algo, family(run), run.task_id), []).append(config)
    varying: dict[tuple[str, str], set[str]] = {}
    for (algo, preset, _), group in groups.items():
        keys = {k for config in group for k in config} - IDENTITY_KEYS - {"preset"}
        varying.setdefault((algo, preset), set()).update(
            k for k in keys if len({repr(config.get(k)) for config in group}) > 1
        )
    labels = []
    for run, config in zip(runs, configs, strict=True):
        preset = family(run)
        details = [f"{k}={_plain(config.get(k))}" for k in sorted(varying[(run.algo, preset)])]
        if preset:
            details.insert(0, preset)
        labels.append(f"{run.algo} ({', '.join(details)})" if details else run.algo)
    return labels


def _plain(value: Any) -> str:
    if isinstance(value, tuple):
        return "x".join(str(v) for v in value)
    return str(value)


# ------------------------------------------------------------------------------ curves
def _evaluations(run: Run, metric: str) -> pd.DataFrame:
    """``metric`` at the run's evaluation steps, where it has a number."""
    frame = run.metrics
    if frame.empty:
        return pd.DataFrame({"step": [], metric: []})
    if metric == "training_success":
        steps = frame["step"].to_numpy(dtype=np.int64)
        values = success_between(run.training_episodes(), steps)
        return pd.DataFrame({"step": steps, metric: values}).dropna().reset_index(drop=True)
    if metric not in frame.columns:
        return pd.DataFrame({"step": [], metric: []})
    # Streams may be hand-edited or foreign: a value that is not a number counts as missing.
    values = pd.to_numeric(frame[metric], errors="coerce").astype(float)
    frame = pd.DataFrame({"step": frame["step"].astype(int), metric: values}).dropna()
    return frame.reset_index(drop=True)


def _group_curve(
    evaluations: Sequence[pd.DataFrame], metric: str, reps: int, confidence: float, seed: int
) -> pd.DataFrame | None:
    evaluations = [e for e in evaluations if not e.empty]
    if not evaluations:
        return None
    # Seeds are averaged where all of them have been evaluated: up to the shortest run, on the
    # union of their evaluation steps (interpolated where one seed evaluated at other steps).
    last = min(int(e["step"].iloc[-1]) for e in evaluations)
    steps = np.unique(np.concatenate([e["step"].to_numpy() for e in evaluations]))
    steps = steps[steps <= last]
    values = np.stack([np.interp(steps, e["step"], e[metric]) for e in evaluations])
    mean_curve, low, high, interval = seed_band(
        values, reps, confidence, np.random.default_rng(seed)
    )
    return pd.DataFrame({
        "step": steps, "mean": mean_curve, "low": low, "high": high,
        "n_seeds": len(evaluations), "interval": interval,
    })  # fmt: skip


def learning_curves(
    entries: Sequence[RunEntry], reps: int, confidence: float, seed: int
) -> pd.DataFrame:
    frames = []
    groups: dict[tuple[str, str], list[Run]] = {}
    for entry in entries:
        groups.setdefault((entry.task_id, entry.variant), []).append(entry.run)
    for (task_id, variant), runs in sorted(groups.items()):
        for metric in CURVE_METRICS:
            curve = _group_curve(
                [_evaluations(r, metric) for r in runs], metric, reps, confidence, seed
            )
            if curve is not None:
                frames.append(curve.assign(task_id=task_id, variant=variant, metric=metric))
    columns = ["task_id", "variant", "metric", "step", "mean", "low", "high", "n_seeds", "interval"]
    if not frames:
        return pd.DataFrame(columns=columns)
    return pd.concat(frames, ignore_index=True)[columns]


# ------------------------------------------------------------------------------ final scores
def final_score(run: Run, metric: str, budget_step: int) -> float:
    """The mean of ``metric`` over the run's evaluations in the last ``FINAL_WINDOW`` of the
    budget (at least its last evaluation at or before the budget); NaN when it has none."""
    evaluations = _evaluations(run, metric)
    return final_window_mean(
        evaluations["step"].to_numpy(dtype=np.int64),
        evaluations[metric].to_numpy(dtype=float),
        budget_step,
    )


def final_window_mean(steps: np.ndarray, values: np.ndarray, budget_step: int) -> float:
    """`final_score` on arrays of evaluation steps (increasing) and their finite values: the
    mean over the last ``FINAL_WINDOW`` of the budget, else the last value at or before it; NaN
    when none is."""
    before = steps <= budget_step
    if not before.any():
        return math.nan
    window = before & (steps > budget_step * (1 - FINAL_WINDOW))
    return float(values[window].mean() if window.any() else values[before][-1])


def final_training_success(run: Run, budget_step: int) -> float:
    """The share of the run's training episodes that succeeded among those that ended in the last
    ``FINAL_WINDOW`` of the budget; NaN when it counted none there. Hundreds of episodes against
    a handful of evaluations, which under a fixed task configuration each repeat one episode;
    but episodes of the exploring policy, not the evaluated deterministic one."""
    episodes = run.training_episodes()
    window = episodes[
        (episodes["step"] > budget_step * (1 - FINAL_WINDOW)) & (episodes["step"] <= budget_step)
    ]
    ended = int(window["episodes"].sum())
    return int(window["successes"].sum()) / ended if ended else math.nan


def final_posthoc_success(run: Run, protocol: str, budget_step: int) -> float:
    """The success of the run's post hoc episodes under ``protocol`` (`cac-explain evaluate`) at
    its checkpoints in the last ``FINAL_WINDOW`` of the budget (at least its last evaluated
    checkpoint at or before the budget); NaN where none was run or the task has no success."""
    counts = run.posthoc_checkpoints
    counts = counts[(counts["protocol"] == protocol) & (counts["step"] <= budget_step)]
    counts = counts.dropna(subset=["successes"])
    if counts.empty:
        return math.nan
    window = counts[counts["step"] > budget_step * (1 - FINAL_WINDOW)]
    if window.empty:
        window = counts.tail(1)  # sorted by step
    return float(window["successes"].sum() / window["episodes"].sum())


def _score_metric(runs: Sequence[Run], metric: str) -> str:
    if metric == "auto":
        has_success = all(_evaluations(run, "success_rate").size for run in runs)
        return "success_rate" if has_success else "return"
    if metric not in METRIC_CHOICES:
        raise ComparisonError(f"metric is one of {', '.join(METRIC_CHOICES)}; not {metric!r}")
    return metric


def run_names(runs: Sequence[Run]) -> list[str]:
    """Each run by the shortest tail of its path that no other compared run shares (its folder's
    name, with as many parent folders as it takes to tell two apart)."""
    parts = [Path(run.path).resolve().parts for run in runs]
    names = []
    for mine in parts:
        depth = 1
        while depth < len(mine) and sum(p[-depth:] == mine[-depth:] for p in parts) > 1:
            depth += 1
        names.append("/".join(mine[-depth:]))
    return names


def score_table(
    entries: Sequence[RunEntry], score_metric: str, budget_steps: Mapping[str, int]
) -> pd.DataFrame:
    rows = []
    for entry, name in zip(entries, run_names([e.run for e in entries]), strict=True):
        run = entry.run
        last = run.metrics["step"].iloc[-1] if not run.metrics.empty else None
        rows.append({
            "run": name,
            "task_id": run.task_id,
            "variant": entry.variant,
            "algo": run.algo,
            "seed": run.seed,
            "last_eval_step": None if last is None else int(last),
            "final_success_rate": final_score(run, "success_rate", budget_steps[run.task_id]),
            "final_return": final_score(run, "mean_return", budget_steps[run.task_id]),
            "final_training_success": final_training_success(run, budget_steps[run.task_id]),
            "final_stochastic_success": final_posthoc_success(
                run, "stochastic", budget_steps[run.task_id]
            ),
            "final_held_out_success": final_posthoc_success(
                run, "held-out", budget_steps[run.task_id]
            ),
        })  # fmt: skip
    table = pd.DataFrame(rows)
    if score_metric == "success_rate":
        table["score"] = table["final_success_rate"]
    else:
        # Returns are on each task's own scale; aggregates over tasks need one fixed scale per
        # task. Normalising against the compared runs themselves would make the best of them 1
        # by construction, so a task without a fixed reference has no score.
        references = {task: return_reference(task) for task in table["task_id"].unique()}
        low = table["task_id"].map(lambda task: (references[task] or (np.nan, np.nan))[0])
        high = table["task_id"].map(lambda task: (references[task] or (np.nan, np.nan))[1])
        table["score"] = (table["final_return"] - low) / (high - low)
    return table


def return_reference(task_id: str) -> tuple[float, float] | None:
    """The fixed (lowest, highest) episode return of a task, where one exists: DeepMind Control
    rewards each step in [0, 1] (`dm_control.utils.rewards.tolerance`), so an episode of T steps
    returns between 0 and T. Meta-World's and Gymnasium's returns have no fixed scale: None."""
    from cac_explain.envs.registry import list_tasks

    for spec in list_tasks():
        if spec.task_id == task_id:
            if spec.suite == "dmc" and spec.max_episode_steps:
                return 0.0, float(spec.max_episode_steps)
            return None
    return None


def aggregate_tables(
    scores: pd.DataFrame, reps: int, confidence: float, seed: int
) -> tuple[pd.DataFrame, pd.DataFrame, list[str]]:
    """Fig. 4's metrics per variant on the tasks every variant has scores on, and the
    probability of improvement, with its interval, between every ordered pair of variants."""
    warnings: list[str] = []
    usable = scores.dropna(subset=["score"])
    per_variant = usable.groupby("variant")["task_id"].apply(set)
    common = set.intersection(*per_variant) if len(per_variant) else set()
    left_out = set(usable["task_id"]) - common
    if left_out:
        warnings.append(
            "aggregates use the tasks every variant has scores on; left out: "
            + ", ".join(sorted(left_out))
        )
    rows, task_scores = [], {}
    for variant in sorted(per_variant.index):
        mine = usable[(usable["variant"] == variant) & usable["task_id"].isin(common)]
        if mine.empty:
            continue
        task_scores[variant] = [
            group["score"].to_numpy() for _, group in sorted(mine.groupby("task_id"))
        ]
        estimates = interval_estimates(
            task_scores[variant], reps=reps, confidence=confidence, seed=seed
        )
        rows += [{"variant": variant, **vars(estimate)} for estimate in estimates.values()]
    improvement = []
    for x, sx in task_scores.items():
        for y, sy in task_scores.items():
            if x != y:
                estimate = improvement_interval(sx, sy, reps=reps, confidence=confidence, seed=seed)
                improvement.append({"variant_x": x, "variant_y": y, **vars(estimate)})
    aggregates = pd.DataFrame(
        rows,
        columns=["variant", "metric", "estimate", "low", "high", "n_tasks", "n_runs", "interval"],
    )
    improvement_columns = ["variant_x", "variant_y", "probability", "low", "high", "interval",
                           "n_x", "n_y"]  # fmt: skip
    return aggregates, pd.DataFrame(improvement, columns=improvement_columns), warnings


def seeds_column(difference: float) -> str:
    """The seeds-needed table's column for a difference of mean scores: seeds_for_0_2 for 0.2."""
    return f"seeds_for_{difference:g}".replace(".", "_")


SEEDS_NEEDED_COLUMNS = [
    "task_id", "variant_x", "variant_y", "n_x", "n_y", "mean_x", "mean_y", "pooled_sd",
    "detectable_difference", *(seeds_column(d) for d in DIFFERENCES),
]  # fmt: skip


def seeds_needed_table(scores: pd.DataFrame) -> pd.DataFrame:
    """Per task and unordered pair of variants, the power analysis of their final scores: the
    smallest difference the present seeds detect with 80 % power, and the seeds per variant that
    differences of 0.1, 0.2 and 0.3 would need at the pooled spread seen
    (`seed_statistics.seeds_needed_for`)."""
    rows = []
    usable = scores.dropna(subset=["score"])
    for task_id, task in sorted(usable.groupby("task_id")):
        per_variant = {v: g["score"].to_numpy() for v, g in sorted(task.groupby("variant"))}
        names = list(per_variant)
        for i, x in enumerate(names):
            for y in names[i + 1 :]:
                analysis = seeds_needed_for(task_id, x, per_variant[x], y, per_variant[y])
                rows.append({
                    "task_id": task_id, "variant_x": x, "variant_y": y,
                    "n_x": analysis.n_x, "n_y": analysis.n_y,
                    "mean_x": float(per_variant[x].mean()), "mean_y": float(per_variant[y].mean()),
                    "pooled_sd": analysis.pooled_sd,
                    "detectable_difference": analysis.detectable_difference,
                    **{seeds_column(d): analysis.seeds_needed[d] for d in DIFFERENCES},
                })  # fmt: skip
    return pd.DataFrame(rows, columns=SEEDS_NEEDED_COLUMNS)


# ------------------------------------------------------------------------------ compute time
def training_seconds(run: Run) -> tuple[float, float, int]:
    """(wall seconds, causal-discovery seconds, steps) of a run's training so far. Runs that
    record ``wall_seconds`` give it directly; older ones integrate their logged throughput."""
    train = run.train_scalars
    if train.empty:
        return math.nan, math.nan, 0
    steps = int(train["step"].iloc[-1])

    def column(name: str) -> np.ndarray:
        if name not in train:
            return np.full(len(train), np.nan)
        return pd.to_numeric(train[name], errors="coerce").to_numpy(dtype=float)

    causal = float(column("causal_seconds_total")[-1])
    wall = column("wall_seconds")
    if np.isfinite(wall).all():
        return float(wall[-1]), causal, steps
    step_gaps = np.diff(np.concatenate([[0], train["step"].to_numpy()]))
    rates = column("steps_per_s")
    usable = np.isfinite(rates) & (rates > 0)
    # Without a throughput for every logged interval the total would be an undercount.
    total = float(np.sum(step_gaps / rates)) if usable.all() else math.nan
    return total, causal, steps


def compute_time_table(entries: Sequence[RunEntry]) -> pd.DataFrame:
    rows = []
    for entry in entries:
        wall, causal, steps = training_seconds(entry.run)
        rows.append({
            "task_id": entry.task_id, "variant": entry.variant, "wall_hours": wall / 3600,
            "causal_hours": causal / 3600, "steps": steps,
        })  # fmt: skip
    per_run = pd.DataFrame(rows)
    table = per_run.groupby(["task_id", "variant"], as_index=False).agg(
        n_runs=("steps", "size"),
        steps=("steps", "mean"),
        wall_hours=("wall_hours", "mean"),
        wall_hours_std=("wall_hours", "std"),
        causal_hours=("causal_hours", "mean"),
    )
    # Per million steps too: runs of different lengths (a resumed or cut run) stay comparable.
    table["wall_hours_per_1m_steps"] = table["wall_hours"] / table["steps"] * 1e6
    return table


# ------------------------------------------------------------------------------ entry point
def compare_runs(
    sources: Iterable[str | os.PathLike[str] | Run],
    *,
    metric: str = "auto",
    at_step: int | None = None,
    reps: int = DEFAULT_REPS,
    confidence: float = DEFAULT_CONFIDENCE,
    seed: int = 0,
) -> Comparison:
    """Compare every run in ``sources`` (runs, run directories or folders of runs).

    ``metric``: what the aggregates score (``auto``: the success rate where every run has one,
    else the return normalised by a fixed per-task reference, `return_reference`). ``at_step``:
    the step budget for final scores; by default, per task, the last evaluation step all of that
    task's runs reached. ``reps``,
    ``confidence`` and ``seed`` set the bootstraps, which are reproducible for a given seed."""
    runs, warnings = gather_runs(sources)
    entries = [RunEntry(run, label) for run, label in zip(runs, variant_labels(runs), strict=True)]
    evaluated = [e for e in entries if not e.run.metrics.empty]
    for entry, name in zip(entries, run_names(runs), strict=True):
        if entry.run.metrics.empty:
            warnings.append(f"{entry.label} ({name}) has no evaluations yet")
    if not evaluated:
        raise ComparisonError("none of the runs has an evaluation yet; nothing to compare")
    if at_step is not None and at_step <= 0:
        raise ComparisonError(f"the step budget must be positive, got {at_step}")
    budgets: dict[str, int] = {}
    for entry in evaluated:
        last = int(entry.run.metrics["step"].iloc[-1])
        budgets[entry.task_id] = min(budgets.get(entry.task_id, last), last)
    if at_step is not None:
        budgets = dict.fromkeys(budgets, at_step)
    for entry in entries:
        budgets.setdefault(entry.task_id, at_step or 0)
    score_metric = _score_metric([e.run for e in evaluated], metric)
    scores = score_table(entries, score_metric, budgets)
    if score_metric == "return":
        unreferenced = [task for task in sorted(budgets) if return_reference(task) is None]
        if unreferenced:
            warnings.append(
                "no normalised-return score or aggregate for " + ", ".join(unreferenced)
                + ": its returns have no fixed reference (only DeepMind Control's do)"
            )  # fmt: skip
    aggregates, improvement, aggregate_warnings = aggregate_tables(scores, reps, confidence, seed)
    return Comparison(
        runs=scores,
        curves=learning_curves(entries, reps, confidence, seed),
        aggregates=aggregates,
        improvement=improvement,
        seeds_needed=seeds_needed_table(scores),
        compute_time=compute_time_table(entries),
        score_metric=score_metric,
        budget_steps=budgets,
        settings={
            "reps": reps,
            "confidence": confidence,
            "seed": seed,
            "final_window": FINAL_WINDOW,
            "aggregates": list(AGGREGATES),
            "min_seeds_for_ci": MIN_SEEDS_FOR_CI,
            "power": POWER,
        },
        warnings=warnings + aggregate_warnings,
        run_paths=[Path(run.path).resolve() for run in runs],
    )
