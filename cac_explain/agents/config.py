"""Hyperparameters of the agents, every one visible in a dataclass (defaults: paper Table 1)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any


@dataclass(frozen=True)
class SACConfig:
    """SAC / CAC (paper Table 1; unspecified values follow the official ACE code, pytorch_sac).

    Table 1 says "MLP with hidden size 512"; the ACE code (and SB3, CleanRL) build that MLP with two
    hidden layers, so `hidden_sizes` is (512, 512) for the actor and for each critic.
    """

    hidden_sizes: tuple[int, ...] = (512, 512)
    batch_size: int = 512
    actor_lr: float = 3e-4
    critic_lr: float = 3e-4
    alpha_lr: float = 3e-4
    gamma: float = 0.99
    tau: float = 0.005
    # Polyak-update the target critics every this many updates (Table 1: "value target updates
    # interval 2"); the actor and the temperature are updated at every update.
    target_update_interval: int = 2
    autotune_alpha: bool = True
    initial_alpha: float = 0.1
    # None: -dim_A (Haarnoja et al. 2018). CAC's weights average 1, so the weighted entropy lives on
    # the same scale and keeps the same target.
    target_entropy: float | None = None
    # log std is squashed into [min, max] by tanh, as in pytorch_sac / ACE.
    log_std_min: float = -5.0
    log_std_max: float = 2.0
    # bf16 autocast for the matmuls (AMX on this CPU, tensor cores on CUDA); master weights, the
    # log-probabilities, the entropy, the temperature and the losses stay fp32.
    bf16: bool = True

    def to_dict(self) -> dict[str, Any]:
        return _json_dict(self)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> SACConfig:
        return _from_json_dict(cls, values)


@dataclass(frozen=True)
class TD3Config:
    """TD3 (Fujimoto et al. 2018) at the widths and batch of Table 1 so the baselines compare."""

    hidden_sizes: tuple[int, ...] = (512, 512)
    batch_size: int = 512
    actor_lr: float = 3e-4
    critic_lr: float = 3e-4
    gamma: float = 0.99
    tau: float = 0.005
    # Target policy smoothing: noise added to the target action, clipped, in action units [-1, 1].
    policy_noise: float = 0.2
    noise_clip: float = 0.5
    # Actor and both targets are updated once every `policy_delay` critic updates.
    policy_delay: int = 2
    # Std of the Gaussian noise act(deterministic=False) adds to explore.
    exploration_noise: float = 0.1
    bf16: bool = True

    def to_dict(self) -> dict[str, Any]:
        return _json_dict(self)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> TD3Config:
        return _from_json_dict(cls, values)


def _json_dict(config: SACConfig | TD3Config) -> dict[str, Any]:
    values = asdict(config)
    values["hidden_sizes"] = list(values["hidden_sizes"])
    return values


def _from_json_dict(cls, values: dict[str, Any]):
    known = {f.name for f in fields(cls)}
    unknown = set(values) - known
    if unknown:
        raise ValueError(f"unknown {cls.__name__} fields: {sorted(unknown)}")
    values = dict(values)
    if "hidden_sizes" in values:
        values["hidden_sizes"] = tuple(int(h) for h in values["hidden_sizes"])
    return cls(**values)
