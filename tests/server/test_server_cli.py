"""`cac-explain serve` arguments: clear errors with exit code 2, the address it prints."""

from __future__ import annotations

import socket
import time

import pytest
from support.runs import short_config

from cac_explain.cli import main, serve


def test_no_argument_without_shipped_runs_asks_for_a_run(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(serve, "DEFAULT_RUNS", tmp_path / "checkpoints")
    assert main(["serve"]) == 2
    message = capsys.readouterr().err
    assert "no shipped runs" in message and "cac-explain serve RUN_OR_FOLDER" in message


@pytest.mark.parametrize("kind", ["missing", "file"])
def test_paths_that_are_no_folder_are_refused(tmp_path, capsys, kind):
    path = tmp_path / "x"
    if kind == "file":
        path.write_text("not a run")
    assert main(["serve", str(path)]) == 2
    assert str(path) in capsys.readouterr().err


def test_a_page_folder_without_its_index_is_refused(trained_run, tmp_path, capsys):
    assert main(["serve", str(trained_run), "--page", str(tmp_path)]) == 2
    assert f"{tmp_path} holds no index.html" in capsys.readouterr().err


def test_an_empty_folder_is_watched_and_a_run_started_there_appears(tmp_path, start_server):
    """Open the dashboard first, train after: a normal start."""
    from cac_explain.training import Trainer

    folder = tmp_path / "runs"
    folder.mkdir()
    server = start_server(folder)
    assert server.get("/api/runs").json() == []
    Trainer(short_config(total_steps=200), folder / "new-run").run()
    for _ in range(100):
        if [run["id"] for run in server.get("/api/runs").json()] == ["new-run"]:
            break
        time.sleep(0.1)
    assert [run["id"] for run in server.get("/api/runs").json()] == ["new-run"]


def test_a_port_in_use_is_a_clear_error(trained_run, capsys):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        assert main(["serve", str(trained_run), "--port", str(port)]) == 2
    assert f"cannot listen on 127.0.0.1:{port}" in capsys.readouterr().err


def test_serve_prints_its_loopback_address_and_help_lists_options(server, capsys):
    assert server.url.startswith("http://127.0.0.1:")
    with pytest.raises(SystemExit):
        main(["serve", "--help"])
    help_text = capsys.readouterr().out
    assert all(option in help_text for option in ("--host", "--port", "--open", "127.0.0.1"))


def test_helper_pool_must_be_a_count(trained_run, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["serve", str(trained_run), "--render-helpers", "-1"])
    assert exit_info.value.code == 2
    assert "--render-helpers: must be >= 0, got -1" in capsys.readouterr().err


@pytest.mark.parametrize("value", ["-1", "nan", "inf", "lots"])
def test_the_render_cache_budget_must_be_megabytes(trained_run, capsys, value):
    with pytest.raises(SystemExit) as exit_info:
        main(["serve", str(trained_run), "--render-cache-mb", value])
    assert exit_info.value.code == 2
    assert "--render-cache-mb" in capsys.readouterr().err
