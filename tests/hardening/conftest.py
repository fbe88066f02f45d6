"""Fixtures of the hardening tests; the runs are written in hardening_support."""

from __future__ import annotations

from pathlib import Path

import pytest
from hardening_support import render_first_checkpoint, write_small_run


@pytest.fixture(scope="session")
def small_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The small run with checkpoint 0's first frames rendered. Shared: tests that damage a run
    copy it first."""
    run = write_small_run(tmp_path_factory.mktemp("hardening") / "small")
    render_first_checkpoint(run)
    return run
