"""Checkpoint state as flat tensors plus a JSON-able dict (the run store writes safetensors)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import torch


@dataclass
class AgentState:
    """Everything an agent needs to continue bit for bit: `tensors` (flat name -> tensor, no
    shared storage, safe for `safetensors.torch.save_file`) and `meta` (JSON-able)."""

    tensors: dict[str, torch.Tensor]
    meta: dict[str, Any]


def module_tensors(module: torch.nn.Module, prefix: str) -> dict[str, torch.Tensor]:
    return {f"{prefix}.{k}": v.detach().clone() for k, v in module.state_dict().items()}


def load_module_tensors(
    module: torch.nn.Module, tensors: dict[str, torch.Tensor], prefix: str
) -> None:
    start = f"{prefix}."
    module.load_state_dict({k[len(start) :]: v for k, v in tensors.items() if k.startswith(start)})


def optimizer_tensors(
    optimizer: torch.optim.Optimizer, prefix: str
) -> tuple[dict[str, torch.Tensor], list[dict[str, Any]]]:
    """An optimizer's per-parameter state as tensors `prefix.<param index>.<key>` and its
    param groups (hyperparameters) as JSON-able dicts."""
    state = optimizer.state_dict()
    tensors: dict[str, torch.Tensor] = {}
    for index, param_state in state["state"].items():
        for key, value in param_state.items():
            if not isinstance(value, torch.Tensor):
                raise TypeError(f"optimizer state {key!r} is {type(value).__name__}, not a tensor")
            tensors[f"{prefix}.{index}.{key}"] = value.detach().clone()
    groups = [
        {k: (list(v) if isinstance(v, tuple) else v) for k, v in group.items()}
        for group in state["param_groups"]
    ]
    return tensors, groups


def load_optimizer_tensors(
    optimizer: torch.optim.Optimizer,
    tensors: dict[str, torch.Tensor],
    groups: list[dict[str, Any]],
    prefix: str,
) -> None:
    per_param: dict[int, dict[str, torch.Tensor]] = {}
    start = f"{prefix}."
    for name, value in tensors.items():
        if name.startswith(start):
            index, key = name[len(start) :].split(".", 1)
            per_param.setdefault(int(index), {})[key] = value
    restored_groups = [
        {k: (tuple(v) if k == "betas" else v) for k, v in group.items()} for group in groups
    ]
    optimizer.load_state_dict({"state": per_param, "param_groups": restored_groups})


def check_compatible(meta: dict[str, Any], algo: str, obs_dim: int, act_dim: int) -> None:
    """Refuse a checkpoint of another algorithm or other dimensions, naming both."""
    if (meta.get("algo"), meta.get("obs_dim"), meta.get("act_dim")) != (algo, obs_dim, act_dim):
        raise ValueError(
            f"checkpoint is {meta.get('algo')} {meta.get('obs_dim')}->{meta.get('act_dim')}, "
            f"agent is {algo} {obs_dim}->{act_dim}"
        )


def pack_agent_state(
    agent: Any,
    modules: Sequence[str],
    optimizers: Mapping[str, torch.optim.Optimizer],
    extra: Mapping[str, torch.Tensor],
) -> AgentState:
    """An agent's networks (attribute names in `modules`), optimizers, RNG, counters and
    `extra` tensors, as one AgentState."""
    tensors: dict[str, torch.Tensor] = {}
    for name in modules:
        tensors.update(module_tensors(getattr(agent, name), name))
    tensors.update(extra)
    tensors["generator_state"] = agent.generator.get_state().clone()
    groups = {}
    for name, optimizer in optimizers.items():
        optimizer_state, groups[name] = optimizer_tensors(optimizer, name)
        tensors.update(optimizer_state)
    meta = {
        "algo": agent.algo,
        "obs_dim": agent.obs_dim,
        "act_dim": agent.act_dim,
        "config": agent.config.to_dict(),
        "num_updates": agent.num_updates,
        "optimizer_param_groups": groups,
    }
    return AgentState(tensors=tensors, meta=meta)


def unpack_agent_state(
    agent: Any,
    state: AgentState,
    modules: Sequence[str],
    optimizers: Mapping[str, torch.optim.Optimizer],
) -> dict[str, torch.Tensor]:
    """Load what `pack_agent_state` stored into `agent`; returns the tensors for its extras."""
    meta, tensors = state.meta, state.tensors
    check_compatible(meta, agent.algo, agent.obs_dim, agent.act_dim)
    for name in modules:
        load_module_tensors(getattr(agent, name), tensors, name)
    agent.generator.set_state(tensors["generator_state"].cpu())
    for name, optimizer in optimizers.items():
        load_optimizer_tensors(optimizer, tensors, meta["optimizer_param_groups"][name], name)
    agent.num_updates = int(meta["num_updates"])
    return tensors
