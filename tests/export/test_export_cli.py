"""`cac-explain export`: every kind of export from the command line."""

import json

import pandas as pd
import pytest
from export_sample_runs import write_sample_run
from support.runs import METAWORLD_ACTIONS as ACTIONS

from cac_explain.cli import main


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    return write_sample_run(tmp_path_factory.mktemp("cli") / "run")


def test_default_export_is_the_long_csv_beside_the_working_directory(
    run_dir, tmp_path, monkeypatch, capsys
):
    monkeypatch.chdir(tmp_path)
    assert main(["export", str(run_dir)]) == 0
    written = tmp_path / "run-timeline.csv"
    assert capsys.readouterr().out.strip() == "run-timeline.csv"
    assert set(ACTIONS) <= set(pd.read_csv(written)["dimension"])


@pytest.mark.parametrize(
    ("what", "fmt", "magic"),
    [
        ("timeline", "pdf", b"%PDF"),
        ("timeline", "svg", b"<?xml"),
        ("curves", "png", b"\x89PNG"),
        ("timeline", "rrd", b"RRF"),
        ("curves", "parquet", b"PAR1"),
    ],
)
def test_formats_from_the_command_line(run_dir, tmp_path, what, fmt, magic):
    out = tmp_path / f"out.{fmt}"
    argv = ["export", str(run_dir), "--what", what, "--format", fmt, "--out", str(out)]
    assert main([*argv, "--size", "double"]) == 0
    assert out.read_bytes().startswith(magic)


def test_stages_to_stdout(run_dir, capsysbinary):
    assert main(["export", str(run_dir), "--what", "stages", "--out", "-"]) == 0
    document = json.loads(capsysbinary.readouterr().out)
    assert len(document["stages"]) == 3


def test_errors_exit_2_with_a_message(run_dir, tmp_path, capsys):
    assert main(["export", str(tmp_path / "nowhere")]) == 2
    assert main(["export", str(run_dir), "--what", "curves", "--format", "txt"]) == 2
    assert main(["export", str(run_dir), "--what", "rollout"]) == 2
    errors = capsys.readouterr().err
    assert "no such run directory" in errors and "curves exports as csv" in errors
    assert "no policy checkpoint to roll out" in errors


def test_a_folder_of_runs_and_an_ignored_step_are_refused_in_one_line(run_dir, capsys):
    assert main(["export", str(run_dir.parent), "--format", "pdf"]) == 2
    assert capsys.readouterr().err == (
        f"cac-explain export: {run_dir.parent} is a folder of runs, not a run: name one of run\n"
    )
    assert main(["export", str(run_dir), "--what", "timeline", "--step", "5000"]) == 2
    assert capsys.readouterr().err == (
        "cac-explain export: --step picks a rollout's checkpoint; --what timeline takes no step\n"
    )
