"""Comparison tables and figures (Fig. 4, Fig. 8, curves), and `cac-explain compare`."""

import io
import json
import subprocess
import sys

import pandas as pd
import pytest
from compare_sample_runs import write_run
from pypdf import PdfReader

from cac_explain.compare import compare_runs
from cac_explain.export.comparison_figures import (
    comparison_figure_bytes,
    comparison_table_bytes,
    export_comparison,
)

EXPECTED_TABLES = ("runs", "curves", "aggregates", "improvement", "seeds_needed", "compute_time")


@pytest.fixture(scope="module")
def sample_comparison(tmp_path_factory):
    folder = tmp_path_factory.mktemp("runs")
    for seed in (0, 1):
        write_run(folder, f"reach-cac-{seed}", seed=seed, successes=[0.0, 0.5, 1.0])
        write_run(folder, f"reach-sac-{seed}", algo="sac", seed=seed, successes=[0.0, 0.0, 0.5])
        write_run(folder, f"push-cac-{seed}", task_id="metaworld/push-v3", seed=seed,
                  successes=[0.0, 0.0, 0.5 * seed])  # fmt: skip
        write_run(folder, f"push-sac-{seed}", task_id="metaworld/push-v3", algo="sac",
                  seed=seed, successes=[0.0, 0.0, 0.0])  # fmt: skip
    return folder, compare_runs([folder], reps=300)


def test_every_table_round_trips_in_every_format(sample_comparison):
    _, comparison = sample_comparison
    for table in EXPECTED_TABLES:
        frame = getattr(comparison, table)
        csv = pd.read_csv(io.BytesIO(comparison_table_bytes(comparison, table, "csv")))
        assert list(csv.columns) == list(frame.columns) and len(csv) == len(frame)
        parquet = pd.read_parquet(io.BytesIO(comparison_table_bytes(comparison, table, "parquet")))
        pd.testing.assert_frame_equal(parquet, frame.reset_index(drop=True), check_dtype=False)
        document = json.loads(comparison_table_bytes(comparison, table, "json"))
        assert document["budget_steps"] == {
            "metaworld/push-v3": 3000,
            "metaworld/reach-v3": 3000,
        } and len(document[table]) == len(frame)
    with pytest.raises(ValueError, match="a comparison table is one of"):
        comparison_table_bytes(comparison, "everything")


@pytest.mark.parametrize("what", ["curves", "aggregates", "compute-time"])
def test_figures_are_vector_pdfs_with_text(sample_comparison, what):
    _, comparison = sample_comparison
    text = PdfReader(io.BytesIO(comparison_figure_bytes(comparison, what))).pages[0]
    words = text.extract_text()
    assert "cac" in words and "sac" in words
    if what == "aggregates":
        assert all(name in words for name in ("Median", "IQM", "Mean", "Optimality Gap"))
    assert comparison_figure_bytes(comparison, what, "svg").lstrip().startswith(b"<?xml")
    assert comparison_figure_bytes(comparison, what, "png")[:8] == b"\x89PNG\r\n\x1a\n"


def test_export_writes_everything_and_rejects_unknown_formats(sample_comparison, tmp_path):
    _, comparison = sample_comparison
    written = export_comparison(comparison, tmp_path / "out", table_formats=("csv", "json"),
                                figure_formats=("svg",))  # fmt: skip
    names = sorted(path.name for path in written)
    assert names == sorted(
        [f"{t}.{f}" for t in EXPECTED_TABLES for f in ("csv", "json")]
        + ["curves.svg", "aggregates.svg", "compute-time.svg"]
    )  # fmt: skip
    with pytest.raises(ValueError, match="exports as"):
        export_comparison(comparison, tmp_path / "bad", figure_formats=("jpg",))
    assert not (tmp_path / "bad").exists()


def test_cli_prints_the_summary_and_exports(sample_comparison, tmp_path):
    folder, _ = sample_comparison
    command = [sys.executable, "-m", "cac_explain", "compare", str(folder), "--reps", "200"]
    result = subprocess.run([*command, "--out", str(tmp_path / "out"), "--figures", "pdf"],
                            capture_output=True, text=True, timeout=120)  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert "8 runs, 2 tasks, variants: cac, sac" in result.stdout
    assert "Optimality Gap" in result.stdout and "probability of improvement" in result.stdout
    assert (tmp_path / "out" / "aggregates.pdf").stat().st_size > 1000
    as_json = subprocess.run([*command, "--json"], capture_output=True, text=True, timeout=120)
    record = json.loads(as_json.stdout)
    assert record["variants"] == ["cac", "sac"] and len(record["aggregates"]) == 8
    bad = subprocess.run([*command[:-2], str(tmp_path / "nowhere")], capture_output=True,
                         text=True, timeout=60)  # fmt: skip
    assert bad.returncode == 2 and "does not exist" in bad.stderr
    bad_format = subprocess.run([*command, "--tables", "xlsx"], capture_output=True, text=True,
                                timeout=60)  # fmt: skip
    assert bad_format.returncode == 2 and "table formats are" in bad_format.stderr
