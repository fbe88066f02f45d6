"""The SAC backbone of the ACE code where Table 1 is silent (model/model.py, model/algorithm.py):
temperature, log-std clamp, 3 hidden layers (ELU then ReLU), Xavier init, fp32 Q heads; and the
pytorch_sac values that the `pytorch-sac` presets keep."""

import dataclasses
import math

import pytest
import torch
from support.replay import fixed_batch
from torch import nn

from cac_explain.agents import Policy, SACConfig, TwinCritic, make_agent
from cac_explain.agents.config import LEGACY_SAC_FIELDS

OBS_DIM, ACT_DIM = 6, 3


def _batch(batch_size=64, seed=0):
    return fixed_batch(OBS_DIM, ACT_DIM, batch_size, seed, terminal_share=0.0)


def test_paper_defaults_are_ace_values():
    config = SACConfig()
    assert config.hidden_sizes == (512, 512, 512)
    assert (config.first_activation, config.activation) == ("elu", "relu")
    assert config.weight_init == "xavier_uniform"
    assert (config.log_std_min, config.log_std_max, config.log_std_bounds) == (-20.0, 2.0, "clamp")
    assert config.initial_alpha == 1.0 and config.temperature_loss == "log_alpha"
    assert config.policy_update_interval == config.target_update_interval == 2
    assert config.critic_head_fp32


def test_initial_temperature_is_one_and_moves_at_adams_rate():
    agent = make_agent("cac", OBS_DIM, ACT_DIM, SACConfig(hidden_sizes=(32, 32)), seed=0)
    assert agent.alpha == pytest.approx(1.0)
    assert float(agent.log_alpha.detach()) == 0.0  # ACE: log_alpha = torch.zeros(1)
    batch = _batch()
    agent.update(batch)
    # Adam's first step moves log_alpha by lr whatever the gradient's size.
    assert abs(float(agent.log_alpha.detach())) == pytest.approx(3e-4, rel=1e-3)
    agent.update(batch)  # update 1: no temperature step under ACE's schedule
    assert abs(float(agent.log_alpha.detach())) == pytest.approx(3e-4, rel=1e-3)


def test_log_std_is_clamped_not_squashed():
    policy = Policy(OBS_DIM, ACT_DIM, (16,), log_std_min=-20.0, log_std_max=2.0,
                    log_std_bounds="clamp")  # fmt: skip
    with torch.no_grad():
        policy.head.bias[ACT_DIM:] = torch.tensor([-30.0, 0.5, 7.0])
        policy.head.weight.zero_()
    _, log_std = policy(torch.zeros(2, OBS_DIM))
    assert log_std[0].tolist() == [-20.0, 0.5, 2.0]  # inside the bounds, the head's value itself
    squashed = Policy(OBS_DIM, ACT_DIM, (16,), log_std_min=-5.0, log_std_max=2.0)
    with torch.no_grad():
        squashed.head.bias[ACT_DIM:] = torch.tensor([-30.0, 0.5, 7.0])
        squashed.head.weight.zero_()
    _, log_std = squashed(torch.zeros(2, OBS_DIM))
    expected = [-5.0 + 3.5 * (math.tanh(v) + 1.0) for v in (-30.0, 0.5, 7.0)]
    assert log_std[0].tolist() == pytest.approx(expected, abs=1e-6)


def test_three_hidden_layers_elu_then_relu_with_xavier_init():
    agent = make_agent("cac", OBS_DIM, ACT_DIM, SACConfig(hidden_sizes=(64, 64, 64)), seed=0)
    linears = [m for m in agent.actor.trunk if isinstance(m, nn.Linear)]
    activations = [type(m) for m in agent.actor.trunk if not isinstance(m, nn.Linear)]
    assert [layer.out_features for layer in linears] == [64, 64, 64]
    assert activations == [nn.ELU, nn.ReLU, nn.ReLU]
    assert agent.critic.activations == ("elu", "relu", "relu")
    assert len(agent.critic.weights) == 4  # 3 hidden layers and the output
    for layer in linears:
        bound = math.sqrt(6.0 / (layer.in_features + layer.out_features))
        assert layer.weight.abs().max() <= bound
        assert layer.weight.abs().max() > 0.9 * bound  # the whole range is used
        assert torch.all(layer.bias == 0)
    # ACE's mean and log-std heads are separate layers of ACT_DIM outputs: their own bound.
    head_bound = math.sqrt(6.0 / (64 + ACT_DIM))
    assert agent.actor.head.weight.abs().max() <= head_bound
    for weight, bias in zip(agent.critic.weights, agent.critic.biases, strict=True):
        fan_in, fan_out = weight.shape[1:]
        assert weight.abs().max() <= math.sqrt(6.0 / (fan_in + fan_out))
        assert torch.all(bias == 0)


def test_critic_elu_matches_a_reference_mlp():
    critic = TwinCritic(OBS_DIM, ACT_DIM, (16, 16), activations=("elu", "relu"),
                        generator=torch.Generator().manual_seed(0))  # fmt: skip
    obs, action = torch.randn(5, OBS_DIM), torch.rand(5, ACT_DIM)
    x = torch.cat([obs, action], -1)
    for i in range(2):
        w, b = [p[i] for p in critic.weights], [p[i] for p in critic.biases]
        h = nn.functional.elu(x @ w[0] + b[0])
        h = nn.functional.relu(h @ w[1] + b[1])
        torch.testing.assert_close(critic(obs, action)[i], (h @ w[2] + b[2]).squeeze(-1))


def test_fp32_q_head_under_bf16():
    """Q values near 100: a bf16 output layer rounds them to a 0.5 grid, the fp32 head does not."""
    generator = torch.Generator().manual_seed(0)
    critic = TwinCritic(OBS_DIM, ACT_DIM, (64, 64), generator=generator, head_fp32=True)
    with torch.no_grad():
        critic.biases[-1].fill_(117.0)
    obs, action = torch.randn(256, OBS_DIM), torch.rand(256, ACT_DIM)
    critic.bf16 = True
    q_fp32_head = critic(obs, action)
    critic.head_fp32 = False
    q_bf16_head = critic(obs, action)
    assert q_fp32_head.dtype == q_bf16_head.dtype == torch.float32
    on_grid = lambda q: torch.all(q * 2 == torch.round(q * 2))  # noqa: E731
    assert on_grid(q_bf16_head)
    assert not on_grid(q_fp32_head)
    critic.bf16 = False
    with torch.no_grad():
        exact = critic(obs, action)  # fp32 throughout
    assert (q_fp32_head - exact).abs().max() < (q_bf16_head - exact).abs().max()


def test_legacy_fields_reproduce_the_pytorch_sac_backbone():
    legacy = SACConfig.from_dict({"hidden_sizes": [32, 32]})  # a run.json from before the fields
    assert legacy == SACConfig(**{**LEGACY_SAC_FIELDS, "hidden_sizes": (32, 32)})
    agent = make_agent("sac", OBS_DIM, ACT_DIM, legacy, seed=0)
    assert agent.alpha == pytest.approx(0.1)
    assert agent.actor.config()["log_std_bounds"] == "tanh"
    assert agent.actor.config()["activations"] == ["relu", "relu"]
    assert not agent.critic.head_fp32


def test_old_policy_checkpoint_config_loads_as_relu_tanh():
    """Checkpoints from before this change carry one "activation" and no log_std_bounds."""
    old = make_agent("sac", OBS_DIM, ACT_DIM, SACConfig.from_dict({"hidden_sizes": [32, 32]}))
    old.bf16 = False  # a restored Policy's forward is fp32; on bf16 hardware the agent's is not
    config = old.policy_config()
    config["activation"] = "relu"
    del config["activations"], config["log_std_bounds"]
    restored = Policy.from_state_dict(old.policy_state_dict(), config)
    obs = torch.randn(4, OBS_DIM)
    for a, b in zip(restored(obs), old.actor(obs), strict=True):
        torch.testing.assert_close(a, b)


def test_per_dimension_entropy_follows_the_log_std():
    config = dataclasses.replace(SACConfig(hidden_sizes=(32, 32)), policy_update_interval=1)
    agent = make_agent("cac", OBS_DIM, ACT_DIM, config, seed=0)
    with torch.no_grad():
        agent.actor.head.bias[ACT_DIM:] = torch.tensor([-3.0, -1.5, -0.5])
    values = agent.update(_batch())
    entropy, log_std = values["entropy_per_dim"], values["log_std_per_dim"]
    assert entropy[0] < entropy[1] < entropy[2]
    assert log_std[0] < log_std[1] < log_std[2]
