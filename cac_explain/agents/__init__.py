"""Agents of the training backend: CAC (SAC with causal entropy weights), SAC, TD3, replay buffer.

agent = make_agent("cac", obs_dim, act_dim, seed=0)
agent.set_causal_weights(w)            # CAC only; w has shape (act_dim,) and mean 1
action = agent.act(obs, deterministic=False)
scalars = agent.update(replay.sample(agent.config.batch_size, generator))
policy = Policy.from_state_dict(agent.policy_state_dict(), agent.policy_config())
"""

from __future__ import annotations

import torch

from cac_explain.agents.base import Agent, resolve_device
from cac_explain.agents.config import SACConfig, TD3Config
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

ALGOS: tuple[str, ...] = ("cac", "sac", "td3")


def make_agent(
    algo: str,
    obs_dim: int,
    act_dim: int,
    config: SACConfig | TD3Config | None = None,
    *,
    device: torch.device | str = "cpu",
    seed: int = 0,
) -> CausalSAC | TD3:
    """'cac': CausalSAC with settable weights; 'sac': CausalSAC with weights fixed to ones;
    'td3': TD3. `config` defaults to the algorithm's dataclass defaults (paper Table 1)."""
    if algo in ("cac", "sac"):
        if config is not None and not isinstance(config, SACConfig):
            raise TypeError(f"{algo} takes a SACConfig, got {type(config).__name__}")
        return CausalSAC(obs_dim, act_dim, config, causal=algo == "cac", device=device, seed=seed)
    if algo == "td3":
        if config is not None and not isinstance(config, TD3Config):
            raise TypeError(f"td3 takes a TD3Config, got {type(config).__name__}")
        return TD3(obs_dim, act_dim, config, device=device, seed=seed)
    raise ValueError(f"algo must be one of {ALGOS}, got {algo!r}")


__all__ = [
    "ALGOS",
    "TD3",
    "Agent",
    "AgentState",
    "Batch",
    "CausalSAC",
    "Policy",
    "ReplayBuffer",
    "SACConfig",
    "TD3Config",
    "TwinCritic",
    "causal_log_prob",
    "make_agent",
    "resolve_device",
    "sample_tanh_gaussian",
    "tanh_gaussian_log_prob_per_dim",
]
