"""Colours and line styles per dimension, the same in every figure, video and recording.

Okabe & Ito's palette (2008) stays distinguishable under the common colour-vision deficiencies.
A dimension's colour is fixed by its place in the task's action names, so the same task draws
"gripper effort" in the same colour in every figure; past eight dimensions the colours repeat
with a new dash pattern.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

# Ordered for white paper: the light yellow, the hardest to see as a thin line, comes last.
OKABE_ITO = (
    "#0072B2",  # blue
    "#E69F00",  # orange
    "#009E73",  # bluish green
    "#D55E00",  # vermillion
    "#CC79A7",  # reddish purple
    "#56B4E9",  # sky blue
    "#000000",  # black
    "#F0E442",  # yellow
)
# Reward components get the palette in another order, starting away from the first actions'
# colours, so a component line does not read as an action dimension.
COMPONENT_COLORS = tuple(OKABE_ITO[i] for i in (5, 4, 2, 1, 3, 0, 6))
DASH_PATTERNS = ("solid", "dashed", "dotted", "dashdot")
# The paper's stage symbols (Fig. 1: circle, triangle, star), then more in the same spirit.
STAGE_MARKERS = ("o", "^", "*", "D", "s", "P", "X", "v")
# Stage bands alternate between these two greys.
STAGE_SHADES = ("#EBEBEB", "#FFFFFF")


@dataclass(frozen=True)
class DimensionStyle:
    color: str
    linestyle: str


def dimension_styles(names: Sequence[str]) -> dict[str, DimensionStyle]:
    """Each dimension name -> its colour and dash pattern, by position."""
    return {
        name: DimensionStyle(
            color=OKABE_ITO[i % len(OKABE_ITO)],
            linestyle=DASH_PATTERNS[(i // len(OKABE_ITO)) % len(DASH_PATTERNS)],
        )
        for i, name in enumerate(names)
    }


def hex_to_rgb(color: str) -> tuple[int, int, int]:
    value = color.lstrip("#")
    return int(value[0:2], 16), int(value[2:4], 16), int(value[4:6], 16)
