"""Comparisons of served runs (`cac_explain.compare`), kept while none of their runs grew."""

from __future__ import annotations

import threading
from collections.abc import Callable, Hashable

from cac_explain.compare import Comparison

# A comparison is rebuilt only when one of its runs grew; a handful of recent ones are kept.
MAX_CACHED = 16


class ComparisonService:
    """Comparisons by key (the runs and their versions, and the options): built once each."""

    def __init__(self, max_cached: int = MAX_CACHED) -> None:
        self._lock = threading.Lock()
        self._comparisons: dict[Hashable, Comparison] = {}
        self._max_cached = max_cached

    def get_or_build(self, key: Hashable, build: Callable[[], Comparison]) -> Comparison:
        with self._lock:
            found = self._comparisons.get(key)
        if found is not None:
            return found
        comparison = build()  # outside the lock: a comparison takes seconds
        with self._lock:
            self._comparisons[key] = comparison
            while len(self._comparisons) > self._max_cached:
                del self._comparisons[next(iter(self._comparisons))]
        return comparison
