"""A short real run and a real `cac-explain serve` of it (the process wrapper is
`support.server.Server`; `start_server` starts more, from tests/conftest.py)."""

from __future__ import annotations

import shutil
from collections.abc import Iterator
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


@pytest.fixture(scope="session")
def server(trained_run: Path) -> Iterator[Server]:
    with Server(trained_run) as started:
        yield started


@pytest.fixture()
def growing_folder(trained_run: Path, tmp_path: Path) -> Path:
    """A folder holding a copy of the trained run, for tests that append to it."""
    folder = tmp_path / "live"
    shutil.copytree(trained_run, folder / "reach-cac")
    return folder
