"""A small real run for the rendering tests: hammer-v3 with two untrained policy checkpoints,
written by the run store itself (training one would cost the test budget for nothing).

A module of its own (not conftest.py): test files import it by name, and every test folder's
conftest.py is a module called `conftest`, so importing from one picks whichever came first."""

from support.runs import HAMMER, SMALL_AGENT, RunBuilder

TASK_ID = HAMMER
RUN_SEED = 3
CHECKPOINT_STEPS = (1000, 2000)
SHORT = 30  # frames per recorded test rollout


def write_run(path, checkpoint_steps=CHECKPOINT_STEPS, **config_fields):
    """`config_fields` are run.json config fields beside the agent (none: a run written before
    the task variation was recorded, so it replays per-episode)."""
    config = {"agent": SMALL_AGENT.to_dict(), **config_fields}
    with RunBuilder(path, task_id=TASK_ID, config=config, seed=RUN_SEED) as run:
        for index, step in enumerate(checkpoint_steps):
            run.policy(step, seed=index)
    return path
