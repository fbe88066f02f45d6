"""Sweeps: a grid of training runs (tasks x algorithms x study points x seeds) on Ray.

``expand_grid`` turns a sweep command into validated trials without touching Ray; ``run_sweep``
runs them as Ray tasks into one sweep directory (docs/sweep.md). The manifest it writes is read
by ``cac_explain.runs.read_sweep``, which does not import this package.
"""

from cac_explain.sweep.grid import (
    STUDIES,
    TrialSpec,
    Variant,
    expand_grid,
    parse_set,
    study_variants,
)

_RUNNER_NAMES = ("SweepMismatchError", "SweepResult", "TrialOutcome", "connect", "run_sweep")


def __getattr__(name: str):
    # The runner imports Ray (about a second); expanding and checking a grid does not need it.
    if name in _RUNNER_NAMES:
        from cac_explain.sweep import runner

        return getattr(runner, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "STUDIES",
    "SweepMismatchError",
    "SweepResult",
    "TrialOutcome",
    "TrialSpec",
    "Variant",
    "connect",
    "expand_grid",
    "parse_set",
    "run_sweep",
    "study_variants",
]
