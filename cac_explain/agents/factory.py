"""`make_agent`: an agent by algorithm name."""

from __future__ import annotations

import torch

from cac_explain.agents import ALGOS
from cac_explain.agents.config import SACConfig, TD3Config
from cac_explain.agents.sac import CausalSAC
from cac_explain.agents.td3 import TD3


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
    'td3': TD3. `config` defaults to the algorithm's dataclass defaults (the paper preset)."""
    if algo in ("cac", "sac"):
        if config is not None and not isinstance(config, SACConfig):
            raise TypeError(f"{algo} takes a SACConfig, got {type(config).__name__}")
        return CausalSAC(obs_dim, act_dim, config, causal=algo == "cac", device=device, seed=seed)
    if algo == "td3":
        if config is not None and not isinstance(config, TD3Config):
            raise TypeError(f"td3 takes a TD3Config, got {type(config).__name__}")
        return TD3(obs_dim, act_dim, config, device=device, seed=seed)
    raise ValueError(f"algo must be one of {ALGOS}, got {algo!r}")
