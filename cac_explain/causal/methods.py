"""The names of the causal discovery methods, importable without numpy, torch or lingam: the run's
configuration (`runs.config.TrainConfig.causal_method`) and the command line validate against them.

- ``directlingam``: this project's DirectLiNGAM on the varying columns (`causal/direct_lingam.py`);
- ``lingam``: PyPI lingam's DirectLiNGAM on the same columns;
- ``ace``: the official ACE code's computation (`utilis/causal_weight.py`): lingam on the raw
  columns, constant ones included, which on Meta-World yields lingam's identity order and so the
  regression of r on every column;
- ``dagma``: linear DAGMA on the standardised varying columns (the paper's ablation G.2).
"""

from __future__ import annotations

from typing import Literal

Method = Literal["directlingam", "lingam", "ace", "dagma"]
METHODS: tuple[str, ...] = ("directlingam", "lingam", "ace", "dagma")
