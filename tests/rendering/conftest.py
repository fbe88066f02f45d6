"""Fixtures of the rendering tests (the run they use is built in rendering_runs.py)."""

import pytest
from rendering_runs import CHECKPOINT_STEPS, SHORT, write_run


@pytest.fixture(scope="session")
def hammer_run(tmp_path_factory):
    return write_run(tmp_path_factory.mktemp("runs") / "hammer")


@pytest.fixture(scope="session")
def rendered_run(tmp_path_factory):
    """A run whose first checkpoint has a short rollout recorded and rendered at 64x48."""
    from cac_explain.rendering import RolloutCache

    run = write_run(tmp_path_factory.mktemp("runs") / "rendered")
    cache = RolloutCache(run)
    cache.record(CHECKPOINT_STEPS[0], max_steps=SHORT)
    cache.render(CHECKPOINT_STEPS[0], width=64, height=48)
    return run
