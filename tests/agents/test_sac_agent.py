"""CausalSAC: the weighted log-probability of Eq. 2.1 and the three places it enters (Eq. E.1)."""

import dataclasses
import json

import numpy as np
import pytest
import torch
from safetensors.torch import load_file, save_file
from support.replay import fixed_batch as support_batch
from support.replay import random_replay as support_replay
from torch.distributions import Normal, TanhTransform, TransformedDistribution

from cac_explain.agents import (
    TD3,
    AgentState,
    CausalSAC,
    Policy,
    ReplayBuffer,
    SACConfig,
    TD3Config,
    causal_log_prob,
    make_agent,
    native_bf16,
    tanh_gaussian_log_prob_per_dim,
)

OBS_DIM, ACT_DIM = 5, 4
SMALL = SACConfig(hidden_sizes=(64, 64), batch_size=32, bf16=False)


def random_replay(n=200, seed=0):
    return support_replay(OBS_DIM, ACT_DIM, n, seed)


def fixed_batch(batch_size=32, seed=0):
    return support_batch(OBS_DIM, ACT_DIM, batch_size, seed)


def reference_log_prob_per_dim(agent, obs, noise):
    """log pi(a_i|s) per dimension from torch.distributions, in float64."""
    with torch.no_grad():
        mean, log_std = agent.actor(obs)
    mean, std = mean.double(), log_std.double().exp()
    u = mean + std * noise.double()
    squashed = TransformedDistribution(Normal(mean, std), [TanhTransform(cache_size=1)])
    return squashed.log_prob(torch.tanh(u)) if u.abs().max() < 4 else None


def test_act_shapes_bounds_and_determinism():
    agent = make_agent("cac", OBS_DIM, ACT_DIM, SMALL, seed=3)
    obs = np.random.default_rng(0).standard_normal((7, OBS_DIM))
    single = agent.act(obs[0], deterministic=False)
    batch = agent.act(obs, deterministic=False)
    assert single.shape == (ACT_DIM,) and batch.shape == (7, ACT_DIM)
    assert np.all(np.abs(batch) <= 1)
    np.testing.assert_array_equal(agent.act(obs, True), agent.act(obs, True))
    twin = make_agent("cac", OBS_DIM, ACT_DIM, SMALL, seed=3)
    np.testing.assert_array_equal(twin.act(obs[0], False), single)


def test_per_dim_log_prob_matches_torch_distributions():
    gen = torch.Generator().manual_seed(0)
    mean = torch.randn(64, ACT_DIM, generator=gen, dtype=torch.float64)
    log_std = torch.empty(64, ACT_DIM, dtype=torch.float64).uniform_(-1.5, 0.3, generator=gen)
    noise = torch.randn(64, ACT_DIM, generator=gen, dtype=torch.float64)
    u = mean + log_std.exp() * noise
    ours = tanh_gaussian_log_prob_per_dim(u, noise, log_std)
    squashed = TransformedDistribution(Normal(mean, log_std.exp()), [TanhTransform()])
    torch.testing.assert_close(ours, squashed.log_prob(torch.tanh(u)), rtol=1e-7, atol=1e-7)
    # Uniform weights give the usual SAC log-probability, the sum over dimensions.
    torch.testing.assert_close(
        causal_log_prob(ours, torch.ones(ACT_DIM, dtype=torch.float64)), ours.sum(-1)
    )
    # A zero weight removes that dimension's term, tanh correction included.
    w = torch.tensor([2.0, 0.0, 1.0, 1.0], dtype=torch.float64)
    torch.testing.assert_close(causal_log_prob(ours, w), 2 * ours[:, 0] + ours[:, 2] + ours[:, 3])


def test_tanh_correction_is_finite_where_tanh_saturates():
    u = torch.tensor([[-30.0, -12.0, 12.0, 30.0]])
    log_prob = tanh_gaussian_log_prob_per_dim(u, torch.zeros_like(u), torch.zeros_like(u))
    assert torch.all(torch.isfinite(log_prob))
    # log(1 - tanh(u)^2) -> 2 log 2 - 2|u| for large |u|.
    expected = -0.5 * np.log(2 * np.pi) - (2 * np.log(2) - 2 * u.abs())
    torch.testing.assert_close(log_prob, expected.float(), rtol=1e-5, atol=1e-4)


def two_weightings(seed=0):
    """The same agent state under uniform weights and under w2, plus the expected per-dim terms."""
    uniform = make_agent("cac", OBS_DIM, ACT_DIM, SMALL, seed=seed)
    weighted = make_agent("cac", OBS_DIM, ACT_DIM, SMALL, seed=seed)
    w2 = np.array([2.5, 0.0, 0.5, 1.0])
    weighted.set_causal_weights(w2)
    return uniform, weighted, torch.tensor(w2 - 1.0, dtype=torch.float64)


def test_weights_enter_the_soft_bellman_target():
    uniform, weighted, delta_w = two_weightings()
    batch = fixed_batch()
    noise = torch.randn(32, ACT_DIM, generator=torch.Generator().manual_seed(5))
    lp_next = reference_log_prob_per_dim(uniform, batch.next_obs, noise)
    delta = weighted.soft_bellman_target(batch, noise) - uniform.soft_bellman_target(batch, noise)
    # y = r + gamma (1-d) (min Q' - alpha sum_i w_i log pi_i): more weight on a dimension with
    # log pi_i < 0 (entropy > 0) raises the target, by exactly alpha gamma (1-d) dw_i (-log pi_i).
    expected = -uniform.alpha * 0.99 * (1 - batch.terminated.double()) * (lp_next @ delta_w)
    torch.testing.assert_close(delta.double(), expected, rtol=1e-4, atol=1e-5)
    assert delta.abs().max() > 1e-3


def test_weights_enter_the_actor_and_temperature_losses():
    uniform, weighted, delta_w = two_weightings()
    batch = fixed_batch()
    noise = torch.randn(32, ACT_DIM, generator=torch.Generator().manual_seed(6))
    lp = reference_log_prob_per_dim(uniform, batch.obs, noise)
    a, b = uniform.policy_losses(batch, noise), weighted.policy_losses(batch, noise)
    shift = uniform.alpha * (lp @ delta_w).mean()
    # actor: E[alpha sum w_i log pi_i - Q]; temperature (ACE): E[log alpha (-sum w_i log pi_i -
    # target)], whose gradient in log alpha is H_c - target.
    torch.testing.assert_close(
        (b["actor_loss"] - a["actor_loss"]).double(), shift, rtol=1e-4, atol=1e-6
    )
    alpha_grads = [
        torch.autograd.grad(losses["alpha_loss"], agent.log_alpha)[0]
        for agent, losses in ((uniform, a), (weighted, b))
    ]
    torch.testing.assert_close(
        (alpha_grads[1] - alpha_grads[0]).double(), -shift / uniform.alpha, rtol=1e-4, atol=1e-6
    )
    assert abs(float(shift)) > 1e-4
    # The actor's gradient changes with the weights too (the entropy term is differentiated).
    grads = []
    for agent, losses in ((uniform, a), (weighted, b)):
        grads.append(torch.autograd.grad(losses["actor_loss"], agent.actor.head.weight)[0])
    assert not torch.allclose(grads[0], grads[1])


def test_sac_keeps_uniform_weights_and_cac_validates_them():
    sac = make_agent("sac", OBS_DIM, ACT_DIM, SMALL)
    assert sac.algo == "sac" and torch.equal(sac.causal_weights, torch.ones(ACT_DIM))
    with pytest.raises(ValueError, match="uniform"):
        sac.set_causal_weights(np.ones(ACT_DIM))
    cac = make_agent("cac", OBS_DIM, ACT_DIM, SMALL)
    for bad in (np.ones(3), np.array([2.0, 2.0, 2.0, 2.0]), np.array([3.0, -1.0, 1.0, 1.0])):
        with pytest.raises(ValueError):
            cac.set_causal_weights(bad)
    with pytest.raises(TypeError):
        make_agent("td3", OBS_DIM, ACT_DIM, SMALL)


def _changed(before: list[torch.Tensor], module_or_tensors) -> bool:
    now = list(module_or_tensors)
    return any(not torch.equal(b, n) for b, n in zip(before, now, strict=True))


@pytest.mark.parametrize(
    ("config", "policy_steps", "target_steps"),
    [
        # ACE model/algorithm.py: actor, temperature and targets at updates 0, 2, 4.
        (SMALL, [0, 2, 4], [0, 2, 4]),
        # pytorch_sac: actor and temperature every update, targets every 2nd.
        (dataclasses.replace(SMALL, policy_update_interval=1), [0, 1, 2, 3, 4, 5], [0, 2, 4]),
    ],
)
def test_actor_temperature_and_target_update_schedules(config, policy_steps, target_steps):
    agent = make_agent("cac", OBS_DIM, ACT_DIM, config, seed=1)
    batch = fixed_batch()
    seen = {"critic": [], "actor": [], "alpha": [], "target": []}
    for index in range(6):
        before = {
            "critic": [p.clone() for p in agent.critic.parameters()],
            "actor": [p.clone() for p in agent.actor.parameters()],
            "alpha": [agent.log_alpha.detach().clone()],
            "target": [p.clone() for p in agent.critic_target.parameters()],
        }
        target_before = before["target"]
        agent.update(batch)
        now = {
            "critic": agent.critic.parameters(),
            "actor": agent.actor.parameters(),
            "alpha": [agent.log_alpha.detach()],
            "target": agent.critic_target.parameters(),
        }
        for name in seen:
            if _changed(before[name], now[name]):
                seen[name].append(index)
        if index in target_steps:
            for old, online, new in zip(
                target_before, agent.critic.parameters(), agent.critic_target.parameters(),
                strict=True,
            ):  # fmt: skip
                torch.testing.assert_close(new, old + 0.005 * (online - old))
    assert seen == {
        "critic": list(range(6)),
        "actor": policy_steps,
        "alpha": policy_steps,
        "target": target_steps,
    }
    assert agent.num_updates == 6


def test_update_reports_scalars_and_is_seeded():
    metrics = []
    for _ in range(2):
        agent = make_agent("cac", OBS_DIM, ACT_DIM, SMALL, seed=4)
        agent.set_causal_weights(np.array([1.5, 0.5, 1.0, 1.0]))
        metrics.append(agent.update(fixed_batch()))
    assert metrics[0] == metrics[1]
    expected_keys = {
        "critic_loss",
        "actor_loss",
        "alpha_loss",
        "alpha",
        "entropy",
        "weighted_entropy",
        "q_mean",
        "target_q_mean",
        "entropy_per_dim",
        "log_std_per_dim",
    }
    assert set(metrics[0]) == expected_keys
    per_dim = {key: metrics[0].pop(key) for key in ("entropy_per_dim", "log_std_per_dim")}
    assert all(isinstance(v, float) and np.isfinite(v) for v in metrics[0].values())
    assert all(len(v) == ACT_DIM and np.all(np.isfinite(v)) for v in per_dim.values())
    # The per-dimension entropies sum to the entropy; weighted by w, to the weighted entropy.
    assert sum(per_dim["entropy_per_dim"]) == pytest.approx(metrics[0]["entropy"], rel=1e-5)
    weighted = np.dot([1.5, 0.5, 1.0, 1.0], per_dim["entropy_per_dim"])
    assert weighted == pytest.approx(metrics[0]["weighted_entropy"], rel=1e-5)
    assert metrics[0]["entropy"] != metrics[0]["weighted_entropy"]


def test_state_dict_round_trip_gives_the_identical_next_update(tmp_path):
    replay = random_replay()
    agent = make_agent("cac", OBS_DIM, ACT_DIM, SMALL, seed=2)
    agent.set_causal_weights(np.array([0.4, 1.6, 1.0, 1.0]))
    gen = torch.Generator().manual_seed(0)
    for _ in range(3):
        agent.update(replay.sample(32, gen))
    agent.act(np.zeros(OBS_DIM))  # advances the generator; restored state must include it
    state = agent.state_dict()
    # Through the run store's formats: safetensors for tensors, JSON for the rest.
    save_file(state.tensors, tmp_path / "agent.safetensors")
    (tmp_path / "agent.json").write_text(json.dumps(state.meta))
    restored = make_agent("cac", OBS_DIM, ACT_DIM, SMALL, seed=99)
    restored.load_state_dict(
        AgentState(
            load_file(tmp_path / "agent.safetensors"),
            json.loads((tmp_path / "agent.json").read_text()),
        )
    )
    assert restored.num_updates == 3
    batch = fixed_batch(seed=7)
    for _ in range(3):  # 3 updates cross a target update (num_updates 4)
        assert agent.update(batch) == restored.update(batch)
    ours, theirs = agent.state_dict().tensors, restored.state_dict().tensors
    assert ours.keys() == theirs.keys()
    for name, tensor in ours.items():
        assert torch.equal(tensor, theirs[name]), name
    obs = np.ones(OBS_DIM)
    np.testing.assert_array_equal(agent.act(obs), restored.act(obs))


def test_load_refuses_another_algorithm():
    state = make_agent("sac", OBS_DIM, ACT_DIM, SMALL).state_dict()
    with pytest.raises(ValueError, match="sac"):
        make_agent("cac", OBS_DIM, ACT_DIM, SMALL).load_state_dict(state)


def test_policy_from_state_dict_acts_like_the_agent():
    agent = make_agent("cac", OBS_DIM, ACT_DIM, SMALL, seed=5)
    agent.update(fixed_batch())
    config = json.loads(json.dumps(agent.policy_config()))
    assert config["algo"] == "cac" and config["hidden_sizes"] == [64, 64]
    assert all(k.startswith(("trunk.", "head.")) for k in agent.policy_state_dict())
    policy = Policy.from_state_dict(agent.policy_state_dict(), config)
    obs = np.random.default_rng(1).standard_normal((9, OBS_DIM))
    np.testing.assert_array_equal(policy.act(obs, deterministic=True), agent.act(obs, True))
    np.testing.assert_array_equal(policy.act(obs[0]), agent.act(obs[0], True))


def test_bf16_request_follows_the_hardware():
    """bf16 autocast only where bf16 is native; elsewhere emulation would cost ~35x."""
    agent = CausalSAC(OBS_DIM, ACT_DIM, SACConfig(hidden_sizes=(64, 64), bf16=True))
    native = native_bf16(torch.device("cpu"))
    assert agent.bf16 is native
    assert agent.actor.bf16 is agent.critic_target.bf16 is native
    assert CausalSAC(OBS_DIM, ACT_DIM, SACConfig(hidden_sizes=(64, 64), bf16=False)).bf16 is False
    td3 = TD3(OBS_DIM, ACT_DIM, TD3Config(hidden_sizes=(64, 64), bf16=True))
    assert td3.bf16 is native and td3.actor_target.bf16 is native


def test_bf16_autocast_losses_are_close_to_fp32():
    config = SACConfig(hidden_sizes=(256, 256), batch_size=128)
    batch = random_replay().sample(128, torch.Generator().manual_seed(3))
    batch = type(batch)(*(t.clone() for t in batch))
    results = []
    for bf16 in (False, True):
        agent = CausalSAC(OBS_DIM, ACT_DIM, config, seed=8)
        agent.bf16 = bf16  # emulated where the CPU has no bf16: slow, but the same numbers
        agent.set_causal_weights(np.array([1.3, 0.7, 1.0, 1.0]))
        results.append([agent.update(batch) for _ in range(3)][-1])
        # Master weights stay fp32 under autocast.
        assert all(p.dtype == torch.float32 for p in agent.critic.parameters())
    fp32, bf16 = results
    for key in ("critic_loss", "actor_loss", "alpha_loss", "entropy", "q_mean"):
        assert bf16[key] == pytest.approx(fp32[key], rel=0.05, abs=0.02), key
    assert bf16["alpha"] == pytest.approx(fp32["alpha"], rel=1e-4)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")
@pytest.mark.parametrize("algo", ["cac", "td3"])
def test_agents_run_on_cuda(algo):
    from cac_explain.agents import TD3Config

    config = (SACConfig if algo == "cac" else TD3Config)(hidden_sizes=(64, 64), batch_size=32)
    agent = make_agent(algo, OBS_DIM, ACT_DIM, config, device="cuda", seed=0)
    replay = ReplayBuffer(64, OBS_DIM, ACT_DIM, device="cuda")
    rng = np.random.default_rng(0)
    for _ in range(64):
        obs = rng.standard_normal(OBS_DIM)
        replay.add(obs, agent.act(obs), 1.0, obs, False)
    generator = torch.Generator(device="cuda").manual_seed(0)
    for _ in range(2):
        assert all(np.isfinite(v) for v in agent.update(replay.sample(32, generator)).values())
    policy = Policy.from_state_dict(agent.policy_state_dict(), agent.policy_config())
    np.testing.assert_allclose(
        policy.act(np.zeros(OBS_DIM)), agent.act(np.zeros(OBS_DIM), True), atol=1e-5
    )
