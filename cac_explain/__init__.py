"""cac-explain: train Causal Actor-Critic agents and see why they explore the way they do."""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from cac_explain.runs import Run

__version__ = "0.1.0"


def open_run(path: str | os.PathLike[str], *, strict: bool = False) -> Run:
    """``cac_explain.runs.open_run``, imported on first use: ``import cac_explain`` stays light."""
    from cac_explain.runs import open_run as open_run_from_store

    return open_run_from_store(path, strict=strict)
