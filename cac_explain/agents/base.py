"""What the trainer relies on from every agent, and small helpers the agents share."""

from __future__ import annotations

import contextlib
from typing import Any, Protocol

import numpy as np
import torch

from cac_explain.agents.replay import Batch
from cac_explain.agents.state import AgentState


class Agent(Protocol):
    """The interface of `CausalSAC` (algo "cac" / "sac") and `TD3` (algo "td3")."""

    algo: str
    obs_dim: int
    act_dim: int
    device: torch.device
    num_updates: int

    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray: ...

    def update(self, batch: Batch) -> dict[str, float]: ...

    def policy_state_dict(self) -> dict[str, torch.Tensor]: ...

    def policy_config(self) -> dict[str, Any]: ...

    def state_dict(self) -> AgentState: ...

    def load_state_dict(self, state: AgentState) -> None: ...


def resolve_device(device: torch.device | str) -> torch.device:
    """'auto' -> cuda when available, else cpu."""
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(device)


def bf16_autocast(device: torch.device, enabled: bool) -> contextlib.AbstractContextManager:
    """bf16 autocast on `device` (matmuls only; elementwise math keeps the dtype it is given)."""
    return torch.autocast(device.type, dtype=torch.bfloat16, enabled=enabled)


def make_generator(seed: int, device: torch.device) -> torch.Generator:
    generator = torch.Generator(device=device)
    generator.manual_seed(int(seed))
    return generator


def make_adam(params, lr: float, device: torch.device) -> torch.optim.Adam:
    # The fused kernel (one pass over all parameters) exists on CPU and CUDA in torch >= 2.4.
    return torch.optim.Adam(params, lr=lr, fused=device.type in ("cpu", "cuda"))


def scalars(**values: torch.Tensor) -> dict[str, float]:
    """Tensors to floats with one device sync for all of them."""
    floats = torch.stack([v.detach().float().reshape(()) for v in values.values()]).tolist()
    return dict(zip(values, floats, strict=True))


def polyak_update_(
    target_params: list[torch.Tensor], online_params: list[torch.Tensor], tau: float
) -> None:
    """target <- (1 - tau) target + tau online, in place, one fused call for all tensors."""
    with torch.no_grad():
        torch._foreach_lerp_(target_params, online_params, tau)
