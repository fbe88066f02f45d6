"""Fixtures of the hardening tests; the runs and the server process are in hardening_support."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from hardening_support import ServeProcess, render_first_checkpoint, write_small_run


@pytest.fixture(scope="session")
def small_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The small run with checkpoint 0's first frames rendered. Shared: tests that damage a run
    copy it first."""
    run = write_small_run(tmp_path_factory.mktemp("hardening") / "small")
    render_first_checkpoint(run)
    return run


@pytest.fixture()
def serve() -> Iterator[Callable[..., ServeProcess]]:
    """``serve(*args)`` starts a `cac-explain serve` process; each is stopped after the test."""
    started: list[ServeProcess] = []

    def start(*args: str | Path) -> ServeProcess:
        started.append(ServeProcess(tuple(map(str, args))))
        return started[-1]

    yield start
    for process in started:
        process.stop()
