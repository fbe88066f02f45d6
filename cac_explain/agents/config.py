"""Hyperparameters of the agents, every one a named dataclass field with its help text.

Defaults are the `paper` preset: Table 1 where it speaks, the official ACE code where it is silent
(GitHub jity16/ACE-Off-Policy-Actor-Critic-with-Causality-Aware-Entropy-Regularization, read for
this: `model/model.py` builds the networks, `model/algorithm.py` the update, `utilis/
default_config.py` the defaults). `LEGACY_SAC_FIELDS` are the values this project used before it
followed ACE (pytorch_sac-style), kept as the `pytorch-sac` presets so old results can be re-run.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from typing import Any, Protocol

ACTIVATIONS = ("relu", "elu")
WEIGHT_INITS = ("xavier_uniform", "torch_default")
LOG_STD_BOUNDS = ("clamp", "tanh")
TEMPERATURE_LOSSES = ("log_alpha", "alpha")


def _field(default: Any, help: str, choices: tuple[str, ...] | None = None) -> Any:
    metadata = {"help": help, "choices": choices}
    if isinstance(default, (list, dict)):
        return field(default_factory=lambda: default, metadata=metadata)
    return field(default=default, metadata=metadata)


@dataclass(frozen=True)
class SACConfig:
    """SAC / CAC: Table 1, and the ACE code where Table 1 is silent (see each field)."""

    hidden_sizes: tuple[int, ...] = _field(
        (512, 512, 512),
        "hidden layer widths of the actor and of each critic (Table 1: 512; ACE's model.py "
        "builds 3 hidden layers)",
    )
    first_activation: str = _field(
        "elu", "activation after the first hidden layer (ACE model.py: ELU)", ACTIVATIONS
    )
    activation: str = _field(
        "relu", "activation after every later hidden layer (ACE model.py: ReLU)", ACTIVATIONS
    )
    weight_init: str = _field(
        "xavier_uniform",
        "xavier_uniform: Xavier-uniform weights and zero biases (ACE model.py weights_init_); "
        "torch_default: nn.Linear's own",
        WEIGHT_INITS,
    )
    batch_size: int = _field(512, "mini-batch size N (Table 1)")
    actor_lr: float = _field(3e-4, "actor learning rate (Table 1)")
    critic_lr: float = _field(3e-4, "critic learning rate (Table 1)")
    alpha_lr: float = _field(3e-4, "temperature learning rate (ACE: the same lr)")
    gamma: float = _field(0.99, "discount factor (Table 1)")
    tau: float = _field(0.005, "Polyak factor of the target critics (Table 1)")
    policy_update_interval: int = _field(
        2,
        "the actor and the temperature are updated at updates 0, k, 2k, ... (ACE algorithm.py: "
        "`updates % target_update_interval == 0`, so k = 2)",
    )
    target_update_interval: int = _field(
        2, "Polyak step of the target critics at updates 0, k, 2k, ... (Table 1: 2)"
    )
    autotune_alpha: bool = _field(True, "learn the temperature (ACE: automatic_entropy_tuning)")
    initial_alpha: float = _field(
        1.0,
        "temperature at the start (ACE algorithm.py: log_alpha = 0, so alpha = 1 from the first "
        "temperature step on)",
    )
    temperature_loss: str = _field(
        "log_alpha",
        "log_alpha: -log_alpha (log pi + target), ACE algorithm.py; alpha: alpha (-log pi - "
        "target), the gradient scaled by alpha",
        TEMPERATURE_LOSSES,
    )
    target_entropy: float | None = _field(
        None,
        "entropy target; unset: -dim_A. CAC's weights average 1, so the weighted entropy keeps "
        "the same target",
    )
    log_std_min: float = _field(-20.0, "lower log-std bound (ACE model.py: LOG_SIG_MIN = -20)")
    log_std_max: float = _field(2.0, "upper log-std bound (ACE model.py: LOG_SIG_MAX = 2)")
    log_std_bounds: str = _field(
        "clamp",
        "clamp: the head's log std is clamped into the bounds (ACE model.py); tanh: squashed "
        "into them by tanh (pytorch_sac)",
        LOG_STD_BOUNDS,
    )
    critic_head_fp32: bool = _field(
        True,
        "the critics' output layer in fp32 under bf16 autocast: bf16 Q values near 100 are "
        "spaced 0.5 apart, as coarse as the action-value differences the actor learns from",
    )
    bf16: bool = _field(
        True,
        "bf16 autocast for the hidden layers' matmuls where the hardware has bf16 (AMX or "
        "AVX512-BF16 CPUs, CUDA); fp32 elsewhere, where bf16 is emulated and far slower (a "
        "run's run.json records which). Master weights, log-probabilities, entropies and losses "
        "stay fp32",
    )
    compile_losses: bool = _field(
        False,
        "torch.compile the critic and policy loss computations (forward and backward); costs "
        "10-25 s of compiling at the first updates, then the same numbers to float tolerance. "
        "Measured on a 2-core AVX2 CPU in fp32: no faster (the update is matmul-bound there)",
    )
    dormancy_reset: bool = _field(
        False,
        "ACE's gradient-dormancy reset (ACE main_causal.py: reset='reset', on by default there; "
        "not in the CAC paper): at the scheduled updates, the share of the actor's neurons whose "
        "weight gradient is under dormancy_threshold x their layer's mean sets a factor "
        "f = clip(1 - share, 0.2, 0.9), and actor, critics and target critics are each blended "
        "f x network + (1 - f) x a fresh orthogonal init; actor and critic optimizer states "
        "are cleared (ACE model/algorithm.py, model/dormant_utils.py)",
    )
    dormancy_reset_interval: int = _field(
        100_000,
        "updates between dormancy resets, counted from update 0 (ACE: reset_interval 100000); "
        "a multiple of policy_update_interval, so the measure reads that update's actor step",
    )
    dormancy_reset_after: int = _field(
        5000, "no dormancy reset at or before this update index (ACE: `updates > 5000`)"
    )
    dormancy_threshold: float = _field(
        0.05,
        "a neuron is dormant when its weight-gradient norm is under this share of its layer's "
        "mean (ACE: cal_dormant_grad(percentage=0.05))",
    )

    def __post_init__(self) -> None:
        _validate(self)

    def to_dict(self) -> dict[str, Any]:
        return _json_dict(self)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> SACConfig:
        """From `to_dict()`. Fields a run.json written before they existed lacks take their
        pre-ACE values (LEGACY_SAC_FIELDS): that is what such a run trained with."""
        return _from_json_dict(cls, {**LEGACY_SAC_FIELDS, **values})


# What the code computed before the ACE backbone, for every field added since.
LEGACY_SAC_FIELDS: dict[str, Any] = {
    "hidden_sizes": [512, 512],
    "first_activation": "relu",
    "activation": "relu",
    "weight_init": "torch_default",
    "policy_update_interval": 1,
    "initial_alpha": 0.1,
    "temperature_loss": "alpha",
    "log_std_min": -5.0,
    "log_std_max": 2.0,
    "log_std_bounds": "tanh",
    "critic_head_fp32": False,
}


@dataclass(frozen=True)
class TD3Config:
    """TD3 (Fujimoto et al. 2018) at the widths and batch of Table 1 so the baselines compare; the
    ACE code has no TD3, so its networks keep the TD3 paper's two hidden layers."""

    hidden_sizes: tuple[int, ...] = _field((512, 512), "hidden layer widths, actor and critics")
    batch_size: int = _field(512, "mini-batch size")
    actor_lr: float = _field(3e-4, "actor learning rate")
    critic_lr: float = _field(3e-4, "critic learning rate")
    gamma: float = _field(0.99, "discount factor")
    tau: float = _field(0.005, "Polyak factor of the targets")
    policy_noise: float = _field(
        0.2, "std of the target policy smoothing noise, in action units [-1, 1]"
    )
    noise_clip: float = _field(0.5, "clip of the smoothing noise")
    policy_delay: int = _field(2, "actor and both targets updated once every this many updates")
    exploration_noise: float = _field(0.1, "std of the Gaussian noise added to explore")
    critic_head_fp32: bool = _field(True, "the critics' output layer in fp32 under bf16")
    bf16: bool = _field(
        True, "bf16 autocast for the hidden layers' matmuls where the hardware has bf16"
    )

    def __post_init__(self) -> None:
        _validate(self)

    def to_dict(self) -> dict[str, Any]:
        return _json_dict(self)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> TD3Config:
        return _from_json_dict(cls, {"critic_head_fp32": False, **values})


class AgentConfig(Protocol):
    """What the trainer and the run contract ask of every algorithm's hyperparameter class (a
    frozen dataclass whose fields carry `help` and `choices` metadata, as below)."""

    batch_size: int
    bf16: bool

    def to_dict(self) -> dict[str, Any]: ...


def field_help(config_class: type) -> dict[str, tuple[str, tuple[str, ...] | None]]:
    """Each field's (help, choices), for the command line."""
    return {f.name: (f.metadata["help"], f.metadata["choices"]) for f in fields(config_class)}


def _validate(config: SACConfig | TD3Config) -> None:
    object.__setattr__(config, "hidden_sizes", tuple(int(h) for h in config.hidden_sizes))
    if not config.hidden_sizes or min(config.hidden_sizes) <= 0:
        raise ValueError(f"hidden_sizes must be positive widths, got {config.hidden_sizes}")
    for f in fields(config):
        choices = f.metadata["choices"]
        if choices and getattr(config, f.name) not in choices:
            raise ValueError(f"{f.name} must be one of {choices}, got {getattr(config, f.name)!r}")
    for name in ("batch_size", "policy_update_interval", "target_update_interval", "policy_delay",
                 "dormancy_reset_interval"):  # fmt: skip
        if hasattr(config, name) and getattr(config, name) <= 0:
            raise ValueError(f"{name} must be positive, got {getattr(config, name)}")
    if isinstance(config, SACConfig):
        if config.dormancy_reset_interval % config.policy_update_interval:
            raise ValueError(
                "dormancy_reset_interval must be a multiple of policy_update_interval (the "
                "dormant share reads the gradients of that update's actor step), got "
                f"{config.dormancy_reset_interval} and {config.policy_update_interval}"
            )
        if not 0 < config.dormancy_threshold < 1 or config.dormancy_reset_after < 0:
            raise ValueError(
                "dormancy_threshold must lie in (0, 1) and dormancy_reset_after be >= 0, got "
                f"{config.dormancy_threshold} and {config.dormancy_reset_after}"
            )


def _json_dict(config: SACConfig | TD3Config) -> dict[str, Any]:
    values = asdict(config)
    values["hidden_sizes"] = list(values["hidden_sizes"])
    return values


def _from_json_dict(cls, values: dict[str, Any]):
    known = {f.name for f in fields(cls)}
    unknown = set(values) - known
    if unknown:
        raise ValueError(f"unknown {cls.__name__} fields: {sorted(unknown)}")
    return cls(**{k: v for k, v in values.items() if k in known})
