"""Runs side by side (``cac_explain.compare``) and the sweeps that made them."""

from __future__ import annotations

import math
from pathlib import Path as FilePath
from typing import Annotated, Any

from fastapi import APIRouter, HTTPException, Path, Query, Response

from cac_explain.compare import Comparison, ComparisonError, compare_runs
from cac_explain.compare.comparison import CURVE_METRICS
from cac_explain.export.comparison_figures import (
    COMPARISON_TABLES,
    FIGURE_BUILDERS,
    NothingToDraw,
    comparison_figure_bytes,
    comparison_table_bytes,
)
from cac_explain.export.figures import FIGURE_FORMATS
from cac_explain.export.formats import MEDIA_TYPES
from cac_explain.export.tables import TABLE_FORMATS
from cac_explain.runs import RunStoreError
from cac_explain.runs.sweep_manifest import find_sweeps, read_sweep
from cac_explain.server.comparison_service import ComparisonService
from cac_explain.server.deps import MAX_STEP, Comparisons, Registry
from cac_explain.server.http import NOT_FOUND_OR_CONFLICT, attachment
from cac_explain.server.models import ComparisonView, SweepView
from cac_explain.server.registry import RunRegistry

router = APIRouter(tags=["compare"])

FILES = [f"{table}.{fmt}" for table in COMPARISON_TABLES for fmt in TABLE_FORMATS] + [
    f"{what}.{fmt}" for what in FIGURE_BUILDERS for fmt in FIGURE_FORMATS
]
RunIds = Annotated[
    str | None,
    Query(description="comma-separated run ids (default: every run served)", max_length=20_000),
]
Metric = Annotated[
    str, Query(pattern="^(auto|success_rate|return)$", description="what the aggregates score")
]
AtStep = Annotated[
    int | None,
    Query(ge=1, le=MAX_STEP, description="step budget of the final scores (default: per task)"),
]
Reps = Annotated[int, Query(ge=100, le=20_000, description="bootstrap replicates")]


def _selected(registry: RunRegistry, run_ids: str | None) -> list[tuple[str, FilePath, int]]:
    entries = dict(registry.entries)
    if run_ids is None:
        chosen = list(entries)
    else:
        chosen = [run_id.strip() for run_id in run_ids.split(",") if run_id.strip()]
        unknown = [r for r in chosen if r not in entries]
        if unknown or not chosen:
            raise HTTPException(404, f"no runs {unknown or run_ids!r} on this server "
                                f"(runs: {', '.join(entries) or 'none'})")  # fmt: skip
    if not chosen:
        raise HTTPException(409, "this server has no runs to compare")
    return [(r, entries[r].path, entries[r].snapshot.version) for r in dict.fromkeys(chosen)]


def _comparison(
    comparisons: ComparisonService,
    registry: RunRegistry,
    run_ids: str | None,
    metric: str,
    at_step: int | None,
    reps: int,
) -> tuple[list[tuple[str, FilePath, int]], Comparison]:
    selected = _selected(registry, run_ids)
    key = (tuple(selected), metric, at_step, reps)

    def build() -> Comparison:
        try:
            # Fresh readers of the run directories: the registry's own Run objects are
            # refreshed by its polling thread and must not be read from a request thread.
            return compare_runs(
                [path for _, path, _ in selected], metric=metric, at_step=at_step, reps=reps
            )
        except (ComparisonError, RunStoreError) as error:
            raise HTTPException(409, str(error)) from None

    return selected, comparisons.get_or_build(key, build)


def _finite(value: Any) -> Any:
    return None if isinstance(value, float) and not math.isfinite(value) else value


def _view(selected: list[tuple[str, FilePath, int]], comparison: Comparison) -> ComparisonView:
    ids_by_path = {path.resolve(): run_id for run_id, path, _ in selected}
    record = comparison.summary_record()
    runs = [
        {**row, "run_id": ids_by_path.get(path)}
        for row, path in zip(comparison.table_records("runs"), comparison.run_paths, strict=True)
    ]
    curves = []
    for (task_id, variant, metric), group in comparison.curves.groupby(
        ["task_id", "variant", "metric"], sort=True
    ):
        curves.append({
            "task_id": task_id, "variant": variant, "metric": metric,
            "n_seeds": int(group["n_seeds"].iloc[0]), "interval": str(group["interval"].iloc[0]),
            "steps": group["step"].astype(int).tolist(),
            **{c: [_finite(float(v)) for v in group[c]] for c in ("mean", "low", "high")},
        })  # fmt: skip
    return ComparisonView(
        run_ids=[run_id for run_id, _, _ in selected],
        score_metric=comparison.score_metric,
        budget_steps=comparison.budget_steps,
        settings=record["settings"],
        warnings=record["warnings"],
        tasks=record["tasks"],
        variants=record["variants"],
        runs=runs,
        curves=sorted(curves, key=lambda c: (c["task_id"], list(CURVE_METRICS).index(c["metric"]))),
        aggregates=comparison.table_records("aggregates"),
        improvement=comparison.table_records("improvement"),
        seeds_needed=comparison.table_records("seeds_needed"),
        compute_time=comparison.table_records("compute_time"),
        files=[name for name in FILES if _drawable(comparison, name)],
    )


@router.get(
    "/api/comparison",
    response_model=ComparisonView,
    responses=NOT_FOUND_OR_CONFLICT,
    summary="the runs grouped by task and variant: curves with CIs, aggregates, compute time",
)
def get_comparison(
    comparisons: Comparisons,
    registry: Registry,
    runs: RunIds = None,
    metric: Metric = "auto",
    at_step: AtStep = None,
    reps: Reps = 1000,
) -> Response:
    selected, comparison = _comparison(comparisons, registry, runs, metric, at_step, reps)
    body = _view(selected, comparison).model_dump_json().encode()
    return Response(body, media_type="application/json", headers={"Cache-Control": "no-cache"})


@router.get(
    "/api/comparison/files/{name}",
    responses={
        **NOT_FOUND_OR_CONFLICT,
        200: {"content": {m: {} for m in set(MEDIA_TYPES.values())}},
    },
    response_class=Response,
    summary="a comparison table (csv, json, parquet) or figure (pdf, svg, png) as a download",
)
def get_comparison_file(
    comparisons: Comparisons,
    registry: Registry,
    name: Annotated[str, Path(description="one of the comparison's `files`", max_length=40)],
    runs: RunIds = None,
    metric: Metric = "auto",
    at_step: AtStep = None,
    reps: Reps = 1000,
) -> Response:
    if name not in FILES:
        raise HTTPException(404, f"no comparison file {name!r}; choose from {', '.join(FILES)}")
    stem, fmt = name.rsplit(".", 1)
    _, comparison = _comparison(comparisons, registry, runs, metric, at_step, reps)
    try:
        # "curves" and "aggregates" are both tables and figures: the format says which.
        if fmt in TABLE_FORMATS:
            data = comparison_table_bytes(comparison, stem, fmt)
        else:
            data = comparison_figure_bytes(comparison, stem, fmt)
    except NothingToDraw as error:
        raise HTTPException(409, str(error)) from None
    return Response(
        data,
        media_type=MEDIA_TYPES[fmt],
        headers={"Content-Disposition": attachment(f"comparison-{name}")},
    )


def _drawable(comparison: Comparison, name: str) -> bool:
    """Whether the file has something in it: a figure of an empty table (no aggregates where no
    task's scores have a fixed scale, no curves before an evaluation) is left off the list."""
    stem, fmt = name.rsplit(".", 1)
    if fmt in TABLE_FORMATS:
        return True
    tables = {
        "curves": comparison.curves,
        "aggregates": comparison.aggregates,
        "compute-time": comparison.compute_time.dropna(subset=["wall_hours"]),
    }
    return not tables[stem].empty


def _sweep_dirs(registry: RunRegistry) -> list[FilePath]:
    found: dict[FilePath, None] = {}
    for source in registry.sources:
        if source.is_dir():
            found.update(dict.fromkeys(find_sweeps(source)))
    return list(found)


@router.get(
    "/api/sweeps",
    response_model=list[SweepView],
    summary="the sweeps among the served folders, each trial with its state and run id",
)
def list_sweeps(registry: Registry) -> list[SweepView]:
    ids_by_path = {entry.path: run_id for run_id, entry in dict(registry.entries).items()}
    views = []
    for folder in _sweep_dirs(registry):
        try:
            sweep = read_sweep(folder)
        except (OSError, RunStoreError):
            continue  # a half-written or foreign sweep.json: its runs still show as runs
        trials = [
            {**{k: getattr(t, k) for k in ("trial_id", "task_id", "algo", "seed", "overrides",
                                           "status", "checkpoint_step", "total_steps", "error")},
             "run_id": ids_by_path.get(t.run_dir.resolve())}
            for t in sweep.trials
        ]  # fmt: skip
        views.append(
            SweepView(
                name=sweep.name,
                created=sweep.created,
                grid=sweep.grid,
                counts=sweep.counts(),
                trials=trials,
            )
        )
    return views
