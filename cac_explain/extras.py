"""Optional features and the extra that installs each: `pip install 'cac-explain[NAME]'`.

The base install trains, explains, serves and exports; Ray (sweeps), panda-gym with PyBullet
(the panda tasks), dagma (the Dagma ablation) and tensorboard (TensorBoard event files) come as
extras. A feature whose extra is missing
raises `MissingExtraError`, which the command line prints as one line and exits 2.
"""

from __future__ import annotations

import importlib.util

# extra -> the modules it provides
EXTRAS: dict[str, tuple[str, ...]] = {
    "sweep": ("ray",),
    "panda": ("panda_gym", "pybullet"),
    "dagma": ("dagma",),
    "tensorboard": ("tensorboard",),
    "data": ("minari", "h5py"),
}


class MissingExtraError(ImportError):
    """A feature whose optional dependencies are not installed."""

    def __init__(self, feature: str, extra: str) -> None:
        self.feature, self.extra = feature, extra
        super().__init__(f"{feature} needs the [{extra}] extra: pip install 'cac-explain[{extra}]'")


def require(extra: str, feature: str) -> None:
    """Raise MissingExtraError unless every module of `extra` can be imported."""
    if any(importlib.util.find_spec(module) is None for module in EXTRAS[extra]):
        raise MissingExtraError(feature, extra)
