"""Option choices read from the package on first use, so registering a sub-command stays light."""

from __future__ import annotations

import importlib
from collections.abc import Sequence


class LazyChoices(Sequence[str]):
    """``module.attribute`` (any iterable of names) as argparse ``choices``, imported only when
    argparse checks a value or prints help: ``cac_explain.causal`` alone imports torch."""

    def __init__(self, module: str, attribute: str) -> None:
        self.module, self.attribute = module, attribute

    def _names(self) -> tuple[str, ...]:
        return tuple(getattr(importlib.import_module(self.module), self.attribute))

    def __getitem__(self, index):  # type: ignore[override]
        return self._names()[index]

    def __len__(self) -> int:
        return len(self._names())

    def __contains__(self, value: object) -> bool:
        return value in self._names()
