"""A short real run and a real `cac-explain serve` subprocess on a free loopback port (the
process wrapper is `support.server.Server`)."""

from __future__ import annotations

import shutil
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from support.runs import short_config
from support.server import Server

from cac_explain.training import Trainer


@pytest.fixture(scope="session")
def trained_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Intervals at 100..400, evaluations and checkpoints at 200 and 400."""
    path = tmp_path_factory.mktemp("runs") / "reach-cac"
    Trainer(short_config(), path).run()
    return path


@pytest.fixture()
def start_server() -> Iterator[Callable[..., Server]]:
    """``start_server(*args)`` starts one more server; each is stopped after the test."""
    started: list[Server] = []

    def start(*args: str | Path) -> Server:
        started.append(Server(*args))
        return started[-1]

    yield start
    for each in started:
        each.stop()


@pytest.fixture(scope="session")
def server(trained_run: Path) -> Iterator[Server]:
    started = Server(trained_run)
    yield started
    started.stop()


@pytest.fixture()
def growing_folder(trained_run: Path, tmp_path: Path) -> Path:
    """A folder holding a copy of the trained run, for tests that append to it."""
    folder = tmp_path / "live"
    shutil.copytree(trained_run, folder / "reach-cac")
    return folder
