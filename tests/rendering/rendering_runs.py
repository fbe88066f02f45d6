"""A small real run for the rendering tests: hammer-v3 with two untrained policy checkpoints,
written by the run store itself (training one would cost the test budget for nothing).

A module of its own (not conftest.py): test files import it by name, and every test folder's
conftest.py is a module called `conftest`, so importing from one picks whichever came first."""

from cac_explain.agents import SACConfig, make_agent
from cac_explain.envs.metaworld import ACTION_NAMES, OBSERVATION_NAMES
from cac_explain.runs import RunWriter

TASK_ID = "metaworld/hammer-v3"
RUN_SEED = 3
CHECKPOINT_STEPS = (1000, 2000)
SHORT = 30  # frames per recorded test rollout


def write_run(path, checkpoint_steps=CHECKPOINT_STEPS):
    config = SACConfig(hidden_sizes=(32, 32))
    with RunWriter.create(
        path,
        task_id=TASK_ID,
        algo="cac",
        config={"agent": config.to_dict()},
        seed=RUN_SEED,
        action_names=ACTION_NAMES,
        observation_names=OBSERVATION_NAMES,
    ) as writer:
        for index, step in enumerate(checkpoint_steps):
            agent = make_agent("cac", len(OBSERVATION_NAMES), len(ACTION_NAMES), config, seed=index)
            writer.save_policy(step, agent.policy_state_dict(), {"policy": agent.policy_config()})
    return path
