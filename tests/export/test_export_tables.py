"""Timeline, metrics and stages as CSV, JSON and Parquet, read back with their own readers."""

import io
import json

import pandas as pd
import pyarrow.parquet as pq
import pytest
from export_sample_runs import INTERVAL, N_INTERVALS, OBSERVATIONS, write_sample_run
from support.runs import METAWORLD_ACTIONS as ACTIONS

from cac_explain import open_run
from cac_explain.export import export, export_metrics, export_stages, export_timeline


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    return open_run(write_sample_run(tmp_path_factory.mktemp("export") / "run"))


def test_long_csv_names_every_dimension(run):
    table = pd.read_csv(io.BytesIO(export_timeline(run, "csv")))
    assert list(table.columns) == ["step", "dimension", "kind", "weight", "coefficient"]
    assert set(table["dimension"]) == set(ACTIONS) | set(OBSERVATIONS)
    actions = table[table["kind"] == "action"]
    assert len(actions) == N_INTERVALS * len(ACTIONS)
    first = actions[actions["step"] == INTERVAL].set_index("dimension")
    expected = run.timeline.iloc[0]
    for name in ACTIONS:
        assert first.loc[name, "weight"] == pytest.approx(expected[f"weights[{name}]"])
        assert first.loc[name, "coefficient"] == pytest.approx(
            expected[f"action_coefficients[{name}]"]
        )
    assert table[table["kind"] == "observation"]["weight"].isna().all()


def test_wide_csv_columns_carry_the_dimension_names(run, tmp_path):
    path = export_timeline(run, "csv", tmp_path / "wide.csv", layout="wide")
    table = pd.read_csv(path)
    assert {f"weights[{name}]" for name in ACTIONS} <= set(table.columns)
    assert "observation_coefficients[hand x]" in table.columns
    assert json.loads(table["causal_order"].iloc[0]) == [3, 0, 1, 2]
    assert len(table) == N_INTERVALS


def test_parquet_keeps_types_and_the_run_summary(run, tmp_path):
    path = export_timeline(run, "parquet", tmp_path / "timeline.parquet")
    table = pq.read_table(path)
    assert table.schema.field("step").type == "int64"
    assert table.schema.field("weight").type == "double"
    summary = json.loads(table.schema.metadata[b"cac_explain"])
    assert summary["action_names"] == ACTIONS and summary["task_id"] == "metaworld/hammer-v3"
    pd.testing.assert_frame_equal(
        table.to_pandas(), pd.read_csv(io.BytesIO(export_timeline(run, "csv")))
    )


def test_json_is_strict_json_with_nulls_for_missing_values(run):
    document = json.loads(export_timeline(run, "json"))
    assert document["run"]["action_names"] == ACTIONS and document["layout"] == "long"
    observation_row = next(r for r in document["rows"] if r["kind"] == "observation")
    assert observation_row["weight"] is None


def test_metrics_long_and_wide(run):
    long = pd.read_csv(io.BytesIO(export_metrics(run, "csv")))
    assert list(long.columns) == ["step", "stream", "metric", "value"]
    eval_metrics = set(long.loc[long["stream"] == "eval", "metric"])
    assert eval_metrics == {"mean_return", "success_rate", "reward_components[grasp_success]"}
    assert {"losses[critic]", "alpha", "entropy"} <= set(
        long.loc[long["stream"] == "train", "metric"]
    )
    wide = pd.read_parquet(io.BytesIO(export_metrics(run, "parquet", layout="wide")))
    assert {"eval/success_rate", "train/losses[critic]"} <= set(wide.columns)
    assert wide["step"].is_monotonic_increasing and len(wide) == N_INTERVALS


def test_stages_in_every_format(run):
    document = json.loads(export_stages(run, "json"))
    assert len(document["stages"]) == 3
    assert document["stages"][1]["start_step"] == 6 * INTERVAL
    table = pd.read_csv(io.BytesIO(export_stages(run, "csv")))
    assert list(table["stage"]) == [1, 2, 3]
    assert "weight[gripper effort]" in table.columns and "end[success_rate]" in table.columns
    counted = [stage["evaluation_success"][1] for stage in document["stages"]]
    assert table["evaluations"].tolist() == counted and sum(counted) == len(run.metrics)
    assert table["training_episodes"].isna().all()  # the run logged no training episodes
    lines = export_stages(run, "txt").decode().splitlines()
    assert lines == [stage["sentence"] for stage in document["stages"]]


def test_dispatch_defaults_and_refusals(run, tmp_path):
    assert export(run, "stages") == export_stages(run, "json")
    assert export(run, "timeline", "csv") == export_timeline(run, "csv")
    with pytest.raises(ValueError, match="stages exports as"):
        export(run, "stages", "rrd")
    with pytest.raises(ValueError, match="export one of"):
        export(run, "weights")
    # Written atomically: no temp file is left beside the export.
    export(run, "curves", "json", tmp_path / "sub" / "curves.json")
    assert [p.name for p in (tmp_path / "sub").iterdir()] == ["curves.json"]
