"""ACE's gradient-dormancy reset: the measure by hand, the blend, the schedule, the optimizer
reset and an exact resume across a reset."""

import json

import numpy as np
import pytest
import torch
from safetensors.torch import load_file, save_file
from support.replay import fixed_batch, random_replay

from cac_explain.agents import AgentState, CausalSAC, SACConfig, dormancy

OBS_DIM, ACT_DIM = 3, 2
TINY = SACConfig(hidden_sizes=(4, 4), batch_size=16, bf16=False)


def with_reset(**fields):
    values = {"dormancy_reset": True, "dormancy_reset_interval": 4, "dormancy_reset_after": 3}
    return SACConfig(**{**TINY.to_dict(), **values, **fields})


def set_rows(layer, norms):
    """A weight gradient whose rows have the given norms."""
    grad = torch.zeros_like(layer.weight)
    grad[:, 0] = torch.tensor(norms)
    layer.weight_grad.copy_(grad)


def test_dormant_share_and_factor_by_hand():
    agent = CausalSAC(OBS_DIM, ACT_DIM, TINY, seed=0)
    agent.update(fixed_batch(OBS_DIM, ACT_DIM, 16, seed=0))  # fills every gradient
    layers = dormancy.actor_layers(agent.actor)
    # ACE's actor layers: two hidden layers of 4, the mean head of 2, the log-std head of 2.
    assert [tuple(layer.weight.shape) for layer in layers] == [(4, 3), (4, 4), (2, 4), (2, 4)]
    # Layer means 0.7525, 1.0, 1.0, 0.5: under 5 % of them, 0.0376, 0.05, 0.05, 0.025.
    set_rows(layers[0], [1.0, 1.0, 1.0, 0.01])  # 1 dormant
    set_rows(layers[1], [1.0, 1.0, 1.0, 1.0])  # none
    set_rows(layers[2], [1.96, 0.04])  # 0.04 < 0.05: 1 dormant
    set_rows(layers[3], [0.97, 0.03])  # 0.03 >= 0.025: none
    share = dormancy.dormant_share(dormancy.actor_layers(agent.actor), 0.05)
    assert share == pytest.approx(2 / 12)
    assert dormancy.perturb_factor(share) == pytest.approx(5 / 6)
    assert dormancy.perturb_factor(0.05) == pytest.approx(0.9)  # 0.95, clipped
    assert dormancy.perturb_factor(0.5) == pytest.approx(0.5)
    assert dormancy.perturb_factor(0.95) == pytest.approx(0.2)


def test_critic_layers_are_each_critics_layers_in_nn_linear_layout():
    agent = CausalSAC(OBS_DIM, ACT_DIM, TINY, seed=0)
    layers = dormancy.critic_layers(agent.critic)
    assert [tuple(layer.weight.shape) for layer in layers] == [(4, 5), (4, 4), (1, 4)] * 2
    torch.testing.assert_close(layers[3].weight, agent.critic.weights[0][1].T)


def test_blend_keeps_the_factor_of_each_layer_and_adds_a_fresh_orthogonal_one():
    agent = CausalSAC(OBS_DIM, ACT_DIM, TINY, seed=0)
    with torch.no_grad():
        for bias in agent.actor.trunk[0].bias, agent.actor.head.bias:
            bias.fill_(0.3)
    before = [(layer.weight.clone(), layer.bias.clone()) for layer in
              dormancy.actor_layers(agent.actor)]  # fmt: skip
    with torch.no_grad():
        layers = dormancy.actor_layers(agent.actor)
        dormancy.blend_with_fresh_init_(layers, 0.7, torch.Generator().manual_seed(0))
    for layer, (weight, bias) in zip(dormancy.actor_layers(agent.actor), before, strict=True):
        fresh = (layer.weight - 0.7 * weight) / 0.3
        rows, cols = fresh.shape
        gram = fresh @ fresh.T if rows <= cols else fresh.T @ fresh
        torch.testing.assert_close(gram, torch.eye(min(rows, cols)), atol=1e-5, rtol=0)
        torch.testing.assert_close(layer.bias, 0.7 * bias)  # the fresh bias is zero


def run_updates(agent, count, replay, generator):
    return [agent.update(replay.sample(16, generator)) for _ in range(count)]


def test_reset_schedule_blends_all_three_networks_and_clears_two_optimizers():
    replay = random_replay(OBS_DIM, ACT_DIM, 200, seed=0)
    generator = torch.Generator().manual_seed(0)
    agent = CausalSAC(OBS_DIM, ACT_DIM, with_reset(), seed=1)
    scalars = run_updates(agent, 4, replay, generator)  # updates 0-3: index 0 is not > 3
    assert [s["dormancy_resets"] for s in scalars] == [0, 0, 0, 0]
    assert np.isnan(scalars[-1]["dormancy_factor"])
    critic_before = [w.detach().clone() for w in agent.critic.weights]
    target_before = [w.detach().clone() for w in agent.critic_target.weights]
    actor_head_before = agent.actor.head.weight.detach().clone()
    # Update 4 (the actor steps at even updates) measures the actor's gradient, then resets.
    layers = dormancy.actor_layers(agent.actor)
    reset = run_updates(agent, 1, replay, generator)[0]
    assert reset["dormancy_resets"] == 1
    share = reset["dormant_share_actor"]
    assert 0 <= share <= 1 and 0 <= reset["dormant_share_critic"] <= 1
    assert reset["dormancy_factor"] == pytest.approx(dormancy.perturb_factor(share))
    assert len(agent.actor_optimizer.state) == 0 and len(agent.critic_optimizer.state) == 0
    # The temperature's Adam state is kept: its steps at updates 0, 2 and 4 all count.
    assert float(agent.alpha_optimizer.state[agent.log_alpha]["step"]) == 3
    # Each network was blended with its own fresh init: the critic and its target moved apart.
    factor = reset["dormancy_factor"]
    critic_fresh = (agent.critic.weights[1].detach() - factor * critic_before[1]) / (1 - factor)
    target_fresh = (agent.critic_target.weights[1].detach() - factor * target_before[1]) / (
        1 - factor
    )
    assert not torch.allclose(critic_fresh, target_fresh, atol=1e-3)
    assert not torch.allclose(agent.actor.head.weight, actor_head_before)
    assert layers[0].weight.data_ptr() == agent.actor.trunk[0].weight.data_ptr()  # in place
    later = run_updates(agent, 8, replay, generator)  # updates 5-12: resets at 8 and 12
    assert [s["dormancy_resets"] for s in later] == [1, 1, 1, 2, 2, 2, 2, 3]


def test_off_by_default_and_reports_nothing():
    agent = CausalSAC(OBS_DIM, ACT_DIM, TINY, seed=1)
    scalars = agent.update(fixed_batch(OBS_DIM, ACT_DIM, 16, seed=0))
    assert "dormancy_factor" not in scalars and not TINY.dormancy_reset


def test_an_interval_off_the_actor_schedule_is_refused():
    with pytest.raises(ValueError, match="multiple of policy_update_interval"):
        with_reset(dormancy_reset_interval=5)


def test_resume_across_a_reset_is_exact(tmp_path):
    replay = random_replay(OBS_DIM, ACT_DIM, 200, seed=0)
    config = with_reset()
    agent = CausalSAC(OBS_DIM, ACT_DIM, config, seed=1)
    agent.set_causal_weights(np.array([1.5, 0.5]))
    generator = torch.Generator().manual_seed(0)
    run_updates(agent, 6, replay, generator)  # a reset at update 4, the optimizers refilled
    state = agent.state_dict()
    save_file(state.tensors, tmp_path / "agent.safetensors")
    (tmp_path / "agent.json").write_text(json.dumps(state.meta))
    restored = CausalSAC(OBS_DIM, ACT_DIM, config, seed=99)
    restored.load_state_dict(
        AgentState(
            load_file(tmp_path / "agent.safetensors"),
            json.loads((tmp_path / "agent.json").read_text()),
        )
    )
    restored_generator = torch.Generator()
    restored_generator.set_state(generator.get_state())
    ours = run_updates(agent, 8, replay, generator)  # resets at 8 and 12
    theirs = run_updates(restored, 8, replay, restored_generator)
    assert ours == theirs and ours[-1]["dormancy_resets"] == 3
    for name, tensor in agent.state_dict().tensors.items():
        assert torch.equal(tensor, restored.state_dict().tensors[name]), name
