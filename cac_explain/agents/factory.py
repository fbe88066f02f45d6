"""`make_agent`: an agent by algorithm name (its row of `agents/algorithms.py`)."""

from __future__ import annotations

from typing import Any

import torch

from cac_explain.agents.algorithms import algorithm
from cac_explain.agents.base import Agent


def make_agent(
    algo: str,
    obs_dim: int,
    act_dim: int,
    config: Any = None,
    *,
    device: torch.device | str = "cpu",
    seed: int = 0,
) -> Agent:
    """The agent of `algo` ('cac': CausalSAC with settable weights; 'sac': CausalSAC with weights
    fixed to ones; 'td3': TD3; or any registered algorithm). `config` is an instance of the
    algorithm's config class, default its dataclass defaults (the paper preset)."""
    return algorithm(algo).build(obs_dim, act_dim, config, device=device, seed=seed)
