"""TD3: target policy smoothing, delayed actor and target updates, exploration, checkpoints."""

import json

import numpy as np
import torch
from safetensors.torch import load_file, save_file
from support.replay import fixed_batch as support_batch

from cac_explain.agents import TD3, AgentState, Policy, TD3Config, make_agent

OBS_DIM, ACT_DIM = 6, 3
SMALL = TD3Config(hidden_sizes=(64, 64), batch_size=32, bf16=False)


def fixed_batch(seed=0):
    return support_batch(OBS_DIM, ACT_DIM, 32, seed, n=100, terminal_share=0.1)


def test_target_actions_are_smoothed_clipped_and_bounded():
    agent = TD3(
        OBS_DIM,
        ACT_DIM,
        TD3Config(hidden_sizes=(64, 64), policy_noise=0.4, noise_clip=0.5, bf16=False),
    )
    next_obs = torch.randn(4096, OBS_DIM, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        clean, _ = agent.actor_target(next_obs)
    smoothed = agent.smoothed_target_action(next_obs)
    offset = smoothed - clean
    assert smoothed.abs().max() <= 1.0
    assert offset.abs().max() <= 0.5 + 1e-6
    inside = clean.abs() < 0.4  # away from the action bounds, only noise_clip limits the noise
    assert offset[inside].abs().max() > 0.45
    assert 0.25 < offset[inside].std() < 0.4  # a clipped N(0, 0.4^2)


def test_actor_and_targets_update_every_policy_delay_steps():
    agent = make_agent("td3", OBS_DIM, ACT_DIM, SMALL, seed=1)
    batch = fixed_batch()
    actor0 = [p.clone() for p in agent.actor.parameters()]
    targets0 = [
        p.clone() for p in (*agent.actor_target.parameters(), *agent.critic_target.parameters())
    ]
    critic0 = agent.critic.weights[1].clone()
    first = agent.update(batch)
    assert not torch.equal(critic0, agent.critic.weights[1])  # critics learn every update
    assert all(torch.equal(a, b) for a, b in zip(actor0, agent.actor.parameters(), strict=True))
    targets1 = [*agent.actor_target.parameters(), *agent.critic_target.parameters()]
    assert all(torch.equal(a, b) for a, b in zip(targets0, targets1, strict=True))
    assert np.isnan(first["actor_loss"])
    second = agent.update(batch)
    assert np.isfinite(second["actor_loss"])
    assert not torch.equal(actor0[0], agent.actor.trunk[0].weight)
    online = [*agent.actor.parameters(), *agent.critic.parameters()]
    targets2 = [*agent.actor_target.parameters(), *agent.critic_target.parameters()]
    for before, now, source in zip(targets0, targets2, online, strict=True):
        torch.testing.assert_close(now, before + 0.005 * (source - before))


def test_exploration_noise_and_deterministic_action():
    agent = make_agent("td3", OBS_DIM, ACT_DIM, SMALL, seed=2)
    obs = np.zeros((2000, OBS_DIM))
    greedy = agent.act(obs, deterministic=True)
    noisy = agent.act(obs, deterministic=False)
    assert greedy.shape == noisy.shape == (2000, ACT_DIM)
    assert np.all(np.abs(noisy) <= 1)
    assert abs(np.std(noisy - greedy) - 0.1) < 0.01
    assert agent.act(obs[0], deterministic=True).shape == (ACT_DIM,)


def test_state_round_trip_and_policy_checkpoint(tmp_path):
    agent = make_agent("td3", OBS_DIM, ACT_DIM, SMALL, seed=3)
    batch = fixed_batch(1)
    for _ in range(3):
        agent.update(batch)
    state = agent.state_dict()
    save_file(state.tensors, tmp_path / "td3.safetensors")
    restored = make_agent("td3", OBS_DIM, ACT_DIM, SMALL, seed=7)
    restored.load_state_dict(
        AgentState(load_file(tmp_path / "td3.safetensors"), json.loads(json.dumps(state.meta)))
    )
    for _ in range(2):
        assert agent.update(batch) == restored.update(batch)
    policy = Policy.from_state_dict(agent.policy_state_dict(), agent.policy_config())
    assert policy.config()["distribution"] == "deterministic"
    obs = np.random.default_rng(0).standard_normal((5, OBS_DIM))
    np.testing.assert_array_equal(policy.act(obs), agent.act(obs, deterministic=True))
