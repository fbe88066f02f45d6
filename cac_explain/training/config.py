"""Every hyperparameter of a training run, in one dataclass, with the presets."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from cac_explain.agents import SACConfig, TD3Config
from cac_explain.causal import METHODS

ALGOS = ("cac", "sac", "td3")
# sink: the reward is declared a sink (prior knowledge): its row regresses r_t on every varying
#   column. r_t is computed after s_t and a_t, so it cannot cause them (the time order that
#   Theorem B.4 uses to orient a -> r); this is also what the ACE code computes on Meta-World.
# order: DirectLiNGAM searches an order of the varying columns, the reward's included, which may
#   place r_t before some of s_t (impossible in time) and so drop parents of the reward.
# raw: the ACE code's computation itself, lingam on the raw columns (slow).
CAUSAL_PRIORS = ("sink", "order", "raw")


@dataclass(frozen=True)
class TrainConfig:
    """A training run (Algorithm 1). Defaults are the `paper` preset (Table 1)."""

    task_id: str
    algo: str = "cac"
    total_steps: int = 1_000_000
    seed: int = 0
    preset: str = "paper"
    # Uniform random actions before the first update (Table 1 is silent; CleanRL's SAC default).
    learning_starts: int = 5000
    updates_per_step: int = 1  # Table 1: policy updates per step
    replay_capacity: int = 1_000_000
    causal_interval: int = 5000  # I
    causal_samples: int = 5000  # N_c: the newest transitions form the local buffer D_c
    causal_method: str = "directlingam"
    causal_prior: str = "sink"
    # SAC and TD3 runs record the weights causal discovery finds on their data too (not applied),
    # so their behaviour can be explained and compared with CAC's.
    record_causal_weights: bool = True
    eval_every: int = 10_000  # E
    eval_episodes: int = 10  # k deterministic episodes
    checkpoint_every: int = 25_000  # C: a policy checkpoint and a resume state
    train_log_every: int = 1000
    device: str = "auto"
    # torch intra-op threads on CPU (0: torch's default). With bf16 at width 512 one thread is about
    # as fast as two, and two runs side by side on 2 cores then do not fight over them.
    torch_threads: int = 1
    agent: dict[str, Any] = field(default_factory=dict)  # SACConfig / TD3Config fields

    def __post_init__(self) -> None:
        if self.algo not in ALGOS:
            raise ValueError(f"algo must be one of {ALGOS}, got {self.algo!r}")
        if self.causal_prior not in CAUSAL_PRIORS:
            raise ValueError(f"causal_prior must be one of {CAUSAL_PRIORS}")
        if self.causal_method not in METHODS:
            raise ValueError(f"causal_method must be one of {METHODS}")
        for name in ("total_steps", "causal_interval", "causal_samples", "eval_every",
                     "checkpoint_every", "train_log_every", "updates_per_step"):  # fmt: skip
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        if self.eval_episodes < 0 or self.learning_starts < 0:
            raise ValueError("eval_episodes and learning_starts must not be negative")
        self.agent_config()  # validates the agent fields

    def agent_config(self) -> SACConfig | TD3Config:
        config_class = TD3Config if self.algo == "td3" else SACConfig
        known = {f.name for f in dataclasses.fields(config_class)}
        unknown = set(self.agent) - known
        if unknown:
            raise ValueError(f"unknown {config_class.__name__} fields: {sorted(unknown)}")
        return config_class.from_dict({**config_class().to_dict(), **self.agent})

    def to_dict(self) -> dict[str, Any]:
        values = dataclasses.asdict(self)
        values["agent"] = self.agent_config().to_dict()
        return values

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> TrainConfig:
        known = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in values.items() if k in known})


# Presets change only the fields listed; everything else keeps the paper's value.
PRESETS: dict[str, dict[str, Any]] = {
    # Table 1 exactly: hidden 512, batch 512, lr 3e-4, gamma 0.99, tau 0.005, 1 update per step,
    # target update interval 2, N_c = I = 5000.
    "paper": {},
    # For a 2-core CPU: half-width networks and batches (the update is per-op-overhead bound at
    # 256 and runs about twice as fast), evaluation and checkpoints as often as for the paper.
    "fast": {"agent": {"hidden_sizes": [256, 256], "batch_size": 256}},
}


def preset_config(preset: str, **overrides: Any) -> TrainConfig:
    """The preset's TrainConfig with `overrides` applied (None values are ignored)."""
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; choose from {sorted(PRESETS)}")
    values: dict[str, Any] = {"preset": preset, **PRESETS[preset]}
    agent_overrides = overrides.pop("agent", None) or {}
    values.update({k: v for k, v in overrides.items() if v is not None})
    values["agent"] = {**values.get("agent", {}), **agent_overrides}
    return TrainConfig(**values)
