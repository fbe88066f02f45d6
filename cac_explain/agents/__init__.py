"""Agents of the training backend: CAC (SAC with causal entropy weights), SAC, TD3, replay buffer;
the table of algorithms (`algorithms.py`).

agent = make_agent("cac", obs_dim, act_dim, seed=0)
agent.set_causal_weights(w)            # CAC only; w has shape (act_dim,) and mean 1
action = agent.act(obs, deterministic=False)
scalars = agent.update(replay.sample(agent.config.batch_size, generator))
policy = Policy.from_state_dict(agent.policy_state_dict(), agent.policy_config())

Names are imported on first use (PEP 562): the hyperparameter dataclasses of `agents.config` are
read by the command line, which should not pay for importing torch.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from cac_explain.agents.algorithms import (
    ALGORITHMS,
    Algorithm,
    algorithm,
    algorithm_names,
    register_algorithm,
)
from cac_explain.lazy import lazy_attributes

_EXPORTS = {
    "Agent": "base",
    "resolve_device": "base",
    "native_bf16": "base",
    "SACConfig": "config",
    "TD3Config": "config",
    "Policy": "networks",
    "TwinCritic": "networks",
    "sample_tanh_gaussian": "networks",
    "tanh_gaussian_log_prob_per_dim": "networks",
    "Batch": "replay",
    "ReplayBuffer": "replay",
    "CausalSAC": "sac",
    "causal_log_prob": "sac",
    "AgentState": "state",
    "TD3": "td3",
    "make_agent": "factory",
}

if TYPE_CHECKING:
    from cac_explain.agents.base import Agent, native_bf16, resolve_device
    from cac_explain.agents.config import SACConfig, TD3Config
    from cac_explain.agents.factory import make_agent
    from cac_explain.agents.networks import (
        Policy,
        TwinCritic,
        sample_tanh_gaussian,
        tanh_gaussian_log_prob_per_dim,
    )
    from cac_explain.agents.replay import Batch, ReplayBuffer
    from cac_explain.agents.sac import CausalSAC, causal_log_prob
    from cac_explain.agents.state import AgentState
    from cac_explain.agents.td3 import TD3


__getattr__ = lazy_attributes(__name__, _EXPORTS)

__all__ = [
    "ALGORITHMS",
    "TD3",
    "Agent",
    "AgentState",
    "Algorithm",
    "Batch",
    "CausalSAC",
    "Policy",
    "ReplayBuffer",
    "SACConfig",
    "TD3Config",
    "TwinCritic",
    "algorithm",
    "algorithm_names",
    "causal_log_prob",
    "make_agent",
    "native_bf16",
    "register_algorithm",
    "resolve_device",
    "sample_tanh_gaussian",
    "tanh_gaussian_log_prob_per_dim",
]
