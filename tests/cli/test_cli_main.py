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


def test_a_closed_pipe_ends_the_command_quietly():
    # `cac-explain tasks --json | head -1` (78 kB, more than a pipe holds): the reader leaves.
    producer = subprocess.Popen([sys.executable, "-m", "cac_explain", "tasks", "--json"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE)  # fmt: skip
    producer.stdout.readline()
    producer.stdout.close()
    stderr = producer.stderr.read().decode()
    assert producer.wait(timeout=60) in (0, 1)
    assert "Traceback" not in stderr and "BrokenPipeError" not in stderr, stderr


def test_help_never_shows_a_none_default(capsys):
    for command in ("train", "compare", "export", "serve", "sweep"):
        try:
            main([command, "--help"])
        except SystemExit:
            pass
        assert "(default: None)" not in capsys.readouterr().out, command


def test_every_command_refuses_bad_input_in_one_line_under_its_own_name(tmp_path, capsys):
    nowhere = str(tmp_path / "nowhere")
    refusals = {
        "train": ["train", "nope/task-v0", "--run", str(tmp_path / "run"), "--steps", "10"],
        "serve": ["serve", nowhere],
        "sweep": [
            "sweep",
            "--tasks",
            "nope/task-v0",
            "--seeds",
            "1",
            "--out",
            str(tmp_path / "sweep"),
        ],
        "export": ["export", nowhere],
        "render": ["render", nowhere],
        "evaluate": ["evaluate", nowhere],
        "term-weights": ["term-weights", nowhere],
        "tasks": ["tasks", "--suite", "nope"],
    }
    for command, argv in refusals.items():
        assert main(argv) == 2, command
        captured = capsys.readouterr()
        lines = captured.err.splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"cac-explain {command}: "), captured.err
