"""The algorithms this project trains, one `Algorithm` row each, in one table.

Everything that differs between algorithms is a field of its row: which hyperparameter class it
takes, which agent class builds it, which agent entry of a preset it reads, whether the causal
weights act on its policy, whether a sweep's study points vary it. The factory, the run contract
(`runs/config.py`), the command line, the sweep grid and the run reader all read this table, so
a new algorithm is one `register_algorithm` call (docs/extending.md). No torch here: the command
line reads the table, and the agent class is imported only when an agent is built.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

from cac_explain.agents.config import SACConfig, TD3Config

if TYPE_CHECKING:
    import torch

    from cac_explain.agents.base import Agent


@dataclass(frozen=True)
class Algorithm:
    """One trainable algorithm.

    `agent_class` is "module:Class"; the class is called as
    `Class(obs_dim, act_dim, config, device=..., seed=..., algo=name, **agent_options)` and must
    satisfy `agents.base.Agent`. `preset_family` names the agent entry of each preset
    (`runs/config.py` `PRESETS`) that the algorithm's fields come from.
    """

    name: str
    summary: str
    config_class: type
    agent_class: str
    preset_family: str
    applies_weights: bool
    in_study: bool
    agent_options: Mapping[str, Any] = field(default_factory=dict)

    def build(
        self,
        obs_dim: int,
        act_dim: int,
        config: Any = None,
        *,
        device: torch.device | str = "cpu",
        seed: int = 0,
    ) -> Agent:
        """The agent, with `config` (default: the config class's defaults, the paper preset)."""
        if config is not None and not isinstance(config, self.config_class):
            raise TypeError(
                f"{self.name} takes a {self.config_class.__name__}, got {type(config).__name__}"
            )
        module, _, attribute = self.agent_class.partition(":")
        agent_class = getattr(importlib.import_module(module), attribute)
        return agent_class(
            obs_dim, act_dim, config, device=device, seed=seed, algo=self.name,
            **self.agent_options,
        )  # fmt: skip


_ALGORITHMS: dict[str, Algorithm] = {}
# The table, read-only: rows are added through `register_algorithm`, which checks them.
ALGORITHMS: Mapping[str, Algorithm] = MappingProxyType(_ALGORITHMS)


def register_algorithm(algorithm: Algorithm) -> Algorithm:
    """Add a row to the table (ValueError for a name taken or a malformed row)."""
    if algorithm.name in _ALGORITHMS:
        raise ValueError(f"an algorithm named {algorithm.name!r} is registered already")
    if not algorithm.name or algorithm.name != algorithm.name.strip().lower():
        raise ValueError(f"algorithm names are lower case without spaces, got {algorithm.name!r}")
    if ":" not in algorithm.agent_class:
        raise ValueError(f"agent_class must read 'module:Class', got {algorithm.agent_class!r}")
    for method in ("to_dict", "from_dict"):
        if not hasattr(algorithm.config_class, method):
            raise ValueError(f"{algorithm.config_class.__name__} has no {method}")
    _ALGORITHMS[algorithm.name] = algorithm
    return algorithm


def unregister_algorithm(name: str) -> None:
    """Remove a row (for a test's own algorithm, or a plugin unloaded)."""
    _ALGORITHMS.pop(name, None)


def algorithm(name: str) -> Algorithm:
    """The row of `name` (ValueError naming the algorithms otherwise)."""
    try:
        return _ALGORITHMS[name]
    except KeyError:
        raise ValueError(f"algo must be one of {algorithm_names()}, got {name!r}") from None


def algorithm_names() -> tuple[str, ...]:
    """The registered algorithms, in registration order."""
    return tuple(_ALGORITHMS)


def config_classes() -> tuple[type, ...]:
    """Every registered hyperparameter class, each once."""
    return tuple(dict.fromkeys(row.config_class for row in _ALGORITHMS.values()))


def preset_families() -> dict[str, Algorithm]:
    """One algorithm per preset family (the first registered), for listing a preset's values."""
    families: dict[str, Algorithm] = {}
    for row in _ALGORITHMS.values():
        families.setdefault(row.preset_family, row)
    return families


register_algorithm(
    Algorithm(
        name="cac",
        summary="Causal Actor-Critic: SAC whose entropy is weighted by the causal weights",
        config_class=SACConfig,
        agent_class="cac_explain.agents.sac:CausalSAC",
        agent_options={"causal": True},
        preset_family="sac",
        applies_weights=True,
        in_study=True,
    )
)
register_algorithm(
    Algorithm(
        name="sac",
        summary="SAC: CAC's agent with the weights fixed to ones (recorded, not applied)",
        config_class=SACConfig,
        agent_class="cac_explain.agents.sac:CausalSAC",
        agent_options={"causal": False},
        preset_family="sac",
        applies_weights=False,
        in_study=False,
    )
)
register_algorithm(
    Algorithm(
        name="td3",
        summary="TD3 (Fujimoto et al. 2018) at Table 1's widths and batch",
        config_class=TD3Config,
        agent_class="cac_explain.agents.td3:TD3",
        preset_family="td3",
        applies_weights=False,
        in_study=False,
    )
)
