"""What the dashboard and the exports say in words: training stages found in the weight timeline.

``detect_stages(run) -> list[Stage]`` and ``describe_stages(run) -> list[str]``; see
docs/export.md for the method.
"""

from cac_explain.explain.changepoints import find_change_points, noise_scale
from cac_explain.explain.stages import (
    Stage,
    TermChange,
    describe_stages,
    detect_stages,
    format_step,
    progress_signals,
    signal_label,
)

__all__ = [
    "Stage",
    "TermChange",
    "describe_stages",
    "detect_stages",
    "find_change_points",
    "format_step",
    "noise_scale",
    "progress_signals",
    "signal_label",
]
