"""The base of the explain layer's results.

A result is a frozen pydantic model, so the one class is at once what a function returns, what
the dashboard API serves (FastAPI's response models, shown in /docs) and what an export writes:
no hand-written `to_dict` beside a second API class to keep in step with it.
"""

from __future__ import annotations

import json
from typing import Any

from pydantic import BaseModel, ConfigDict


class ExplainResult(BaseModel):
    # NaN and infinity serialise as null: JSON has neither, and a run's records may hold them.
    model_config = ConfigDict(frozen=True, ser_json_inf_nan="null")

    def to_record(self) -> dict[str, Any]:
        """Plain JSON types (tuples as lists, NaN as None)."""
        return json.loads(self.model_dump_json())
