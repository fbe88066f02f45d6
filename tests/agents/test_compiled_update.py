"""The compiled update (`SACConfig.compile_losses`): the same losses and parameters as the eager
update on the same batches, and state round trips that still give an identical next update."""

import dataclasses

import numpy as np
import pytest
import torch
from support.replay import fixed_batch, random_replay

from cac_explain.agents import SACConfig, make_agent

OBS_DIM, ACT_DIM = 6, 3
EAGER = SACConfig(hidden_sizes=(32, 32, 32), batch_size=24, bf16=False)
COMPILED = dataclasses.replace(EAGER, compile_losses=True)
WEIGHTS = np.array([1.6, 0.9, 0.5])
LOSSES = ("critic_loss", "actor_loss", "alpha_loss", "entropy", "weighted_entropy", "q_mean")


def trained(config, updates, seed=3):
    agent = make_agent("cac", OBS_DIM, ACT_DIM, config, seed=seed)
    agent.set_causal_weights(WEIGHTS)
    replay = random_replay(OBS_DIM, ACT_DIM, seed=seed)
    generator = torch.Generator().manual_seed(seed)
    metrics = [agent.update(replay.sample(config.batch_size, generator)) for _ in range(updates)]
    return agent, metrics


def test_compiled_update_computes_the_eager_losses_and_parameters():
    eager, eager_metrics = trained(EAGER, 5)
    compiled, compiled_metrics = trained(COMPILED, 5)
    assert compiled._critic_losses is not compiled.critic_losses  # really the compiled path
    for ours, theirs in zip(compiled_metrics, eager_metrics, strict=True):
        for key in LOSSES:
            assert ours[key] == pytest.approx(theirs[key], rel=1e-4, abs=1e-5), key
        np.testing.assert_allclose(ours["entropy_per_dim"], theirs["entropy_per_dim"], rtol=1e-4)
    for (name, ours), theirs in zip(
        compiled.critic.state_dict().items(), eager.critic.state_dict().values(), strict=True
    ):
        torch.testing.assert_close(ours, theirs, rtol=1e-4, atol=1e-6, msg=name)
    assert compiled.alpha == pytest.approx(eager.alpha, rel=1e-6)


def test_compiled_state_round_trip_gives_the_identical_next_update():
    agent, _ = trained(COMPILED, 3)
    restored = make_agent("cac", OBS_DIM, ACT_DIM, COMPILED, seed=99)
    restored.load_state_dict(agent.state_dict())
    batch = fixed_batch(OBS_DIM, ACT_DIM, COMPILED.batch_size, seed=7)
    for _ in range(3):  # across an actor and a target step (updates 3, 4, 5)
        assert agent.update(batch) == restored.update(batch)
    for name, tensor in agent.state_dict().tensors.items():
        assert torch.equal(tensor, restored.state_dict().tensors[name]), name


def test_a_compiled_runs_state_resumes_in_an_eager_agent():
    """Compiling changes no state: a checkpoint of a compiled run resumes without compiling."""
    agent, _ = trained(COMPILED, 3)
    eager = make_agent("cac", OBS_DIM, ACT_DIM, EAGER, seed=99)
    eager.load_state_dict(agent.state_dict())
    assert eager.state_dict().tensors.keys() == agent.state_dict().tensors.keys()
    batch = fixed_batch(OBS_DIM, ACT_DIM, EAGER.batch_size, seed=8)
    ours, theirs = agent.update(batch), eager.update(batch)
    for key in LOSSES:
        assert ours[key] == pytest.approx(theirs[key], rel=1e-4, abs=1e-5), key
