"""Fixtures more than one test folder uses."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from support.server import Server


@pytest.fixture()
def start_server() -> Iterator[Callable[..., Server]]:
    """``start_server(*args, warm_cache=False)`` starts one more `cac-explain serve` process;
    each is stopped after the test."""
    started: list[Server] = []

    def start(*args: str | Path, **options: bool) -> Server:
        started.append(Server(*args, **options))
        return started[-1]

    yield start
    for server in started:
        server.stop()
