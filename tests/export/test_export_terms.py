"""The reward terms' fits exported as CSV, JSON and Parquet and as the paper figure with their
panels, from real runs: a Reacher-v5 run trained with its terms and fitted post hoc at a
checkpoint, and a copy of a shipped hammer run fitted post hoc; read back with their readers."""

import io
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from export_sample_runs import write_sample_run
from exported_text import exported_text
from term_runs import (
    HAMMER_STEPS,
    REACHER_STEPS,
    fit_post_hoc,
    hammer_with_post_hoc_fits,
    train_reacher,
)

from cac_explain import open_run
from cac_explain.cli import main
from cac_explain.explain import detect_stages
from cac_explain.export import export, export_terms
from cac_explain.export.formats import FORMATS

LONG = ["step", "term", "dimension", "weight", "weight_lo", "weight_hi", "coefficient",
        "coefficient_lo", "coefficient_hi", "ci_level", "variance_share", "fallback_reason",
        "source"]  # fmt: skip


@pytest.fixture(scope="module")
def reacher(tmp_path_factory):
    path = train_reacher(tmp_path_factory.mktemp("reacher") / "run")
    return open_run(fit_post_hoc(path, (300,), samples=200))


@pytest.fixture(scope="module")
def hammer(tmp_path_factory):
    return open_run(hammer_with_post_hoc_fits(tmp_path_factory.mktemp("hammer")))


def test_the_long_csv_is_every_fit_of_every_term_and_dimension(reacher):
    table = pd.read_csv(io.BytesIO(export_terms(reacher, "csv")))
    assert list(table.columns) == LONG
    names = reacher.action_names
    training = table[table["source"] == "training"]
    assert sorted(training["step"].unique()) == list(REACHER_STEPS)
    assert len(training) == len(REACHER_STEPS) * 2 * len(names)
    assert set(table["term"]) == {"dist", "ctrl"} and set(table["dimension"]) == set(names)
    assert list(table.loc[table["source"] == "post hoc", "step"].unique()) == [300]
    assert (table["ci_level"] == 0.9).all() and table["fallback_reason"].isna().all()
    # The numbers are the records' own.
    record = next(r for r in reacher.records("timeline") if r["step"] == 200)["terms"]["ctrl"]
    row = training[(training["step"] == 200) & (training["term"] == "ctrl")]
    np.testing.assert_allclose(row["weight"], record["weights"])
    np.testing.assert_allclose(row["coefficient_hi"], record["action_coefficients_hi"])
    np.testing.assert_allclose(row["variance_share"], record["variance_share"])


def test_json_carries_the_declaration_and_parquet_the_same_table(reacher, tmp_path):
    document = json.loads(export_terms(reacher, "json"))
    assert document["reward_terms"] == reacher.reward_terms
    assert document["reward_terms"]["additive"] is True and document["layout"] == "long"
    assert document["run"]["action_names"] == reacher.action_names
    assert len(document["rows"]) == len(reacher.term_weights)
    assert all(row["fallback_reason"] is None for row in document["rows"])
    path = export(reacher, "terms", "parquet", tmp_path / "terms.parquet")
    table = pq.read_table(path)
    assert table.schema.field("step").type == "int64"
    assert table.schema.field("coefficient").type == "double"
    assert json.loads(table.schema.metadata[b"cac_explain"])["task_id"] == "gym/Reacher-v5"
    read = table.to_pandas()
    csv = pd.read_csv(io.BytesIO(export_terms(reacher, "csv")))
    assert read["fallback_reason"].isna().all()
    pd.testing.assert_frame_equal(read.drop(columns="fallback_reason"),
                                  csv.drop(columns="fallback_reason"))  # fmt: skip


def test_the_wide_layout_has_one_row_per_fit(reacher):
    wide = pd.read_csv(io.BytesIO(export_terms(reacher, "csv", layout="wide")))
    long = reacher.term_weights
    assert len(wide) == len(long) / len(reacher.action_names)
    name = reacher.action_names[1]
    assert {f"weights[{name}]", f"action_coefficients_lo[{name}]", "variance_share"} <= set(wide)
    fit = wide[(wide["step"] == 300) & (wide["term"] == "dist") & (wide["source"] == "post hoc")]
    expected = long[(long["step"] == 300) & (long["term"] == "dist")
                    & (long["source"] == "post hoc") & (long["dimension"] == name)]  # fmt: skip
    assert fit[f"weights[{name}]"].item() == pytest.approx(expected["weight"].item())


def test_the_cli_exports_the_terms_as_data_and_as_the_figure(reacher, tmp_path, capsys):
    out = tmp_path / "terms.csv"
    argv = ["export", str(reacher.path), "--what", "terms"]
    assert main([*argv, "--format", "csv", "--out", str(out)]) == 0
    assert len(pd.read_csv(out)) == len(reacher.term_weights)
    assert main([*argv, "--format", "pdf", "--out", str(tmp_path / "terms.pdf")]) == 0
    assert (tmp_path / "terms.pdf").read_bytes().startswith(b"%PDF")
    assert FORMATS["terms"] == ("csv", "json", "parquet", "pdf", "svg", "png")
    assert "terms: csv | json | parquet | pdf | svg | png" in _export_help(capsys)


def _export_help(capsys) -> str:
    with pytest.raises(SystemExit):
        main(["export", "--help"])
    return " ".join(capsys.readouterr().out.split())


def test_the_figure_adds_one_panel_per_term_and_only_when_asked(reacher):
    from cac_explain.export import timeline_figure

    assert len(timeline_figure(reacher).axes) == 2  # weights, success or return
    with_terms = timeline_figure(reacher, terms=True)
    assert len(with_terms.axes) == 4
    assert [t.get_text() for t in with_terms.axes[1].texts] == ["dist"]
    assert [t.get_text() for t in with_terms.axes[2].texts] == ["ctrl"]


def test_a_run_without_terms_exports_an_empty_table_and_no_figure(tmp_path, capsys):
    path = write_sample_run(tmp_path / "run")
    csv = pd.read_csv(io.BytesIO(export(path, "terms", "csv")))
    assert list(csv.columns) == LONG and csv.empty
    document = json.loads(export(path, "terms", "json"))
    assert document["rows"] == [] and document["reward_terms"] is None
    assert pq.read_table(io.BytesIO(export(path, "terms", "parquet"))).num_rows == 0
    assert main(["export", str(path), "--what", "terms", "--format", "png",
                 "--out", str(tmp_path / "terms.png")]) == 2  # fmt: skip
    assert "has no reward-term fits to draw" in capsys.readouterr().err
    assert not (tmp_path / "terms.png").exists()


def test_a_shipped_runs_post_hoc_fits_export_and_speak_in_its_last_stage(hammer):
    table = pd.read_csv(io.BytesIO(export(hammer, "terms", "csv")))
    assert sorted(table["step"].unique()) == list(HAMMER_STEPS)
    assert (table["source"] == "post hoc").all() and len(table) == 3 * 3 * 4
    declared = json.loads(export(hammer, "terms", "json"))["reward_terms"]
    assert declared["names"] == ["grasp_reward", "in_place_reward", "reward_quat"]
    assert declared["additive"] is False
    *_, before, last = detect_stages(hammer)
    assert before.term_changes == []  # its stage before (390k-430k) has no fitted checkpoint
    assert (last.start_step, last.end_step) == (470_000, 500_000)
    assert {c.source for c in last.term_changes} == {"post hoc"}
    assert {c.fits for c in last.term_changes} == {(1, 2)}  # 450k before; 475k and 500k
    gripper = {c.term: c for c in last.term_changes if c.dimension == "gripper effort"}
    assert set(gripper) == set(declared["names"])
    for change in gripper.values():  # the verdict is what the numbers say, and it is said
        moved = abs(change.after - change.before) > change.half_width
        assert change.verdict in (("with", "against") if moved else ("within noise",))
        assert f"{change.term}'s" in last.sentence.split("; ")[0]
    assert "post hoc coefficient" in last.sentence
    assert last.sentence.startswith("470k-500k steps: gripper effort up 1.19 -> 1.87")
    stages = json.loads(export(hammer, "stages", "json"))["stages"]
    assert stages[-1]["term_changes"] == [c.to_record() for c in last.term_changes]


@pytest.mark.parametrize("fmt", FORMATS["terms"])
def test_no_terms_export_holds_a_path_of_the_machine_that_made_it(reacher, tmp_path, fmt):
    text = exported_text(Path(export(reacher, "terms", fmt, tmp_path / f"terms.{fmt}")))
    for local in {str(reacher.path.parent), str(reacher.path.parent.resolve())}:
        assert local not in text
