"""`make_agent`: an agent by algorithm name."""

from __future__ import annotations

import torch

from cac_explain.agents.config import SACConfig, TD3Config, config_class_of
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
    config_class = config_class_of(algo)
    if config is not None and not isinstance(config, config_class):
        raise TypeError(f"{algo} takes a {config_class.__name__}, got {type(config).__name__}")
    if algo == "td3":
        return TD3(obs_dim, act_dim, config, device=device, seed=seed)
    return CausalSAC(obs_dim, act_dim, config, causal=algo == "cac", device=device, seed=seed)
