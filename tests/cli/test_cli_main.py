"""The `cac-explain` entry point itself."""

import subprocess
import sys

import cac_explain
from cac_explain.cli import main


def test_version(capsys):
    try:
        main(["--version"])
    except SystemExit as exit_:
        assert exit_.code == 0
    assert capsys.readouterr().out.strip() == f"cac-explain {cac_explain.__version__}"


def test_help_lists_every_command(capsys):
    assert main([]) == 0
    out = capsys.readouterr().out
    assert "tasks" in out


def test_console_script_runs_in_a_fresh_process():
    result = subprocess.run(
        [sys.executable, "-m", "cac_explain", "--help"], capture_output=True, text=True, check=True
    )
    assert "usage: cac-explain" in result.stdout
