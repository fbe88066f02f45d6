"""Small numeric helpers shared by readers and writers of records."""

from __future__ import annotations

import math


def finite_or_none(value: float | None) -> float | None:
    """`value` as a float, None where it is missing or not finite (JSON has no NaN)."""
    return None if value is None or not math.isfinite(value) else float(value)
