"""What the trainer relies on from every agent, and small helpers the agents share."""

from __future__ import annotations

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
    bf16: bool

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


def native_bf16(device: torch.device) -> bool:
    """Whether `device` runs bf16 matmuls in hardware: CUDA with bf16 support, or a CPU with AMX
    or AVX512-BF16. Elsewhere (an AVX2-only CPU) oneDNN emulates bf16, measured about 35x slower
    than fp32 on a 2-core AMD EPYC: a bf16 request then runs in fp32 instead."""
    if device.type == "cuda":
        return torch.cuda.is_bf16_supported()
    if device.type == "cpu":
        return any(
            getattr(torch.cpu, probe, lambda: False)()
            for probe in ("_is_amx_tile_supported", "_is_avx512_bf16_supported")
        )
    return False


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
