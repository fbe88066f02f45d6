"""The run's contract: every hyperparameter of a training run in one dataclass, the presets,
what a reader derives from them, and the typed config of an imported run.

The trainer writes `TrainConfig.to_dict()` into run.json, an importer `ImportedRunConfig.
to_dict()`; every reader gets the typed config back from `Run.contract` (`from_dict`, where each
legacy default lives) and asks it (`weights_applied`, `task_options`, `exploration_noise`, ...:
`RunContract`) instead of reading keys.
The command line (`cac-explain train --help`) is generated from these fields, their help texts and
the presets, so a default is written in one place only. No torch: the server and the command line
import this without it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from cac_explain.agents.algorithms import algorithm
from cac_explain.agents.config import LEGACY_SAC_FIELDS, AgentConfig, TD3Config
from cac_explain.causal.methods import METHODS
from cac_explain.envs.base import TASK_VARIATIONS
from cac_explain.envs.seeding import episode_seed

# The causal discovery methods, named once in the causal library (`causal/methods.py`).
CAUSAL_METHODS: tuple[str, ...] = METHODS
# Meta-World's own episode limit, what runs that stored no `metaworld_episode_steps` trained with.
METAWORLD_SUITE_EPISODE_STEPS = 500
# What runs that stored no `task_variation` trained with.
LEGACY_TASK_VARIATION = "per-episode"

# sink: the reward is declared a sink (prior knowledge): its row regresses r_t on every varying
#   column. r_t is computed after s_t and a_t, so it cannot cause them (the time order that
#   Theorem B.4 uses to orient a -> r); this is also what the ACE code computes on Meta-World.
# order: DirectLiNGAM searches an order of the varying columns, the reward's included, which may
#   place r_t before some of s_t (impossible in time) and so drop parents of the reward.
# raw: the ACE code's computation itself, lingam on the raw columns (slow).
CAUSAL_PRIORS = ("sink", "order", "raw")
DEVICES = ("auto", "cpu", "cuda")


def _field(default: Any, help: str, choices: tuple[str, ...] | None = None) -> Any:
    return field(default=default, metadata={"help": help, "choices": choices})


@dataclass(frozen=True)
class TrainConfig:
    """A training run (Algorithm 1). Defaults are the `paper` preset (Table 1, then ACE's code).

    `agent` is an instance of the algorithm's config class (its row of `agents/algorithms.py`:
    SACConfig for CAC and SAC, TD3Config for TD3); a dict of some of its fields is accepted and
    completed from that class's defaults.
    """

    task_id: str
    algo: str = "cac"
    total_steps: int = _field(1_000_000, "env steps of the run (ACE: num_steps 1000001)")
    seed: int = _field(0, "seeds the networks, the replay sampling and every episode")
    preset: str = "paper"
    random_steps: int = _field(
        10_000,
        "env steps of uniform random actions before the policy acts (ACE main_causal.py: "
        "start_steps 10000, overriding default_config.py's 5000)",
    )
    learning_starts: int | None = _field(
        None,
        "gradient updates follow every env step once the replay holds more than this many "
        "transitions; unset: the batch size (ACE main_causal.py: `len(memory) > batch_size`), "
        "so updates run on the random warm-up data before the policy acts",
    )
    task_variation: str = _field(
        "fixed",
        "Meta-World tasks (others record it and ignore it): fixed, one object/goal configuration "
        "drawn from the seed and kept for every episode, also for evaluation (ACE "
        "envs/metaworld_env.py); per-episode, a new configuration at every reset",
        TASK_VARIATIONS,
    )
    updates_per_step: int = _field(1, "gradient updates per env step (Table 1)")
    replay_capacity: int = _field(1_000_000, "replay buffer size (ACE: replay_size)")
    causal_interval: int = _field(5000, "I: env steps between causal steps (Table 1)")
    causal_samples: int = _field(
        5000, "N_c: the newest transitions that form the local buffer D_c (Table 1)"
    )
    causal_method: str = _field("directlingam", "causal discovery method", CAUSAL_METHODS)
    causal_prior: str = _field(
        "sink",
        "sink: the reward is a sink (r_t comes after s_t, a_t); order: DirectLiNGAM orders the "
        "varying columns, reward included; raw: the ACE code's lingam on raw columns",
        CAUSAL_PRIORS,
    )
    causal_bootstrap: int = _field(
        40,
        "B: resamples of D_c refitted at each causal step for the intervals of its weights and "
        "coefficients (0: none); 40 keep the step under 1%% of training at I = 5000",
    )
    causal_ci_level: float = _field(0.9, "level of those percentile intervals")
    record_causal_weights: bool = _field(
        True,
        "SAC and TD3 runs record the weights causal discovery finds on their data too (not "
        "applied), so their behaviour can be explained and compared with CAC's",
    )
    metaworld_episode_steps: int = _field(
        200,
        "episode length on Meta-World tasks (ACE envs/make_env.py: TimeLimit(200)); Meta-World's "
        "own is 500",
    )
    eval_every: int = _field(10_000, "E: env steps between evaluations")
    eval_episodes: int = _field(10, "k: deterministic episodes per evaluation (ACE: 10)")
    checkpoint_every: int = _field(
        25_000, "C: env steps between policy checkpoints and resume states"
    )
    train_log_every: int = _field(1000, "env steps between train records")
    device: str = _field("auto", "auto: cuda when available, else cpu", DEVICES)
    # With bf16 at width 512 one thread is about as fast as two, and two runs side by side on
    # 2 cores then do not fight over them.
    torch_threads: int = _field(1, "CPU intra-op threads, 0 = torch's default")
    agent: AgentConfig | dict[str, Any] | None = None

    def __post_init__(self) -> None:
        algorithm(self.algo)  # ValueError naming the algorithms
        for f in dataclasses.fields(self):
            choices = f.metadata.get("choices")
            if choices and getattr(self, f.name) not in choices:
                raise ValueError(
                    f"{f.name} must be one of {choices}, got {getattr(self, f.name)!r}"
                )
        for name in ("total_steps", "causal_interval", "causal_samples", "eval_every",
                     "checkpoint_every", "train_log_every", "updates_per_step",
                     "metaworld_episode_steps"):  # fmt: skip
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        if self.learning_starts is None:
            batch_size = _agent_config(self.algo, self.agent).batch_size
            object.__setattr__(self, "learning_starts", batch_size)
        for name in ("eval_episodes", "learning_starts", "random_steps", "causal_bootstrap"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must not be negative, got {getattr(self, name)}")
        if not 0 < self.causal_ci_level < 1:
            raise ValueError(f"causal_ci_level must lie in (0, 1), got {self.causal_ci_level}")
        if self.causal_method == "dagma":
            from cac_explain.extras import require

            require("dagma", "the dagma causal method")  # now, not at the first causal step
        object.__setattr__(self, "agent", _agent_config(self.algo, self.agent))

    def agent_config(self) -> AgentConfig:
        assert isinstance(self.agent, algorithm(self.algo).config_class)
        return self.agent

    @property
    def weights_applied(self) -> bool:
        """Whether the causal weights act on the policy (CAC); SAC and TD3 only record them."""
        return algorithm(self.algo).applies_weights

    @property
    def provenance(self) -> None:
        """A run trained here needs no provenance sentence: its configuration says how."""
        return None

    @property
    def step_unit(self) -> str:
        """What the run's steps count."""
        return "environment steps"

    @property
    def episode_steps(self) -> int | None:
        """The episode limit the run trains with: `metaworld_episode_steps` on Meta-World, the
        suite's own elsewhere (None)."""
        if self.task_id.partition("/")[0] != "metaworld":
            return None
        return self.metaworld_episode_steps

    @property
    def exploration_noise(self) -> float:
        """The Gaussian exploration noise in action units: the run's own where its agent has one
        (TD3), the TD3 default otherwise (the unit of the interventional check's perturbation)."""
        return getattr(self.agent_config(), "exploration_noise", TD3Config().exploration_noise)

    def task_options(self, *, evaluation: bool = False) -> dict[str, Any]:
        """`cac_explain.envs.make` arguments of the task the run trains on, or evaluates on
        with `evaluation`; the trainer, the renderer and the interventional check all build it
        from these, so they replay the same episodes.

        Under `fixed` the training and evaluation tasks are one configuration, drawn from the
        run's seed (ACE `envs/metaworld_env.py`: the goal-observable class built with
        `seed=seed`, also the env ACE evaluates on). Under `per-episode` every reset is seeded,
        and the task is built with the seed of the run's first training or evaluation episode.
        """
        seed = (
            self.seed
            if self.task_variation == "fixed"
            else episode_seed(self.seed, 0, evaluation=evaluation)
        )
        return {
            "seed": seed,
            "max_episode_steps": self.episode_steps,
            "task_variation": self.task_variation,
        }

    def to_dict(self) -> dict[str, Any]:
        values = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        values["agent"] = self.agent_config().to_dict()
        return values

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> TrainConfig:
        """From `to_dict()` (run.json). Fields a run written before they existed lacks take the
        values it trained with: Meta-World's 500-step episodes, no bootstrap, a configuration
        re-drawn every episode, as many random steps as steps before the first update, the
        pre-ACE agent fields."""
        known = {f.name for f in dataclasses.fields(cls)}
        values = {
            "metaworld_episode_steps": METAWORLD_SUITE_EPISODE_STEPS,
            "causal_bootstrap": 0,
            "task_variation": LEGACY_TASK_VARIATION,
            **values,
        }
        if "random_steps" not in values and "learning_starts" in values:
            values["random_steps"] = values["learning_starts"]
        algo = values.get("algo", "cac")
        values["agent"] = algorithm(algo).config_class.from_dict(values.get("agent") or {})
        return cls(**{k: v for k, v in values.items() if k in known})


def _agent_config(algo: str, agent: AgentConfig | dict[str, Any] | None) -> AgentConfig:
    config_class = algorithm(algo).config_class
    if agent is not None and not isinstance(agent, dict):
        if not isinstance(agent, config_class):
            raise ValueError(f"{algo} takes a {config_class.__name__}, got {type(agent).__name__}")
        return agent
    overrides = dict(agent or {})
    known = {f.name for f in dataclasses.fields(config_class)}
    unknown = set(overrides) - known
    if unknown:
        raise ValueError(f"unknown {config_class.__name__} fields: {sorted(unknown)}")
    return config_class(**{**config_class().to_dict(), **overrides})


@dataclass(frozen=True)
class ImportedRunConfig:
    """The contract of a run an importer wrote (`cac_explain.importers`: ACE, Stable-Baselines3),
    typed as `TrainConfig` is for a run trained here. It answers the questions every reader asks
    of a run (`RunContract`); what the source did not record stays None and the reader says so.
    """

    source: str  # where the run came from, e.g. "Stable-Baselines3"
    provenance: str  # one sentence said with every figure of the run
    source_files: tuple[str, ...] = ()  # the files read, by name
    source_algo: str | None = None  # the source's own name of its algorithm ("sac", "ppo")
    weights_applied: bool = False  # whether the weights acted in the source's training (ACE)
    # The `envs.make` arguments of the task its policies act in; None: no policies to replay.
    policy_task_options: dict[str, Any] | None = None
    exploration_noise: float | None = None  # action noise of a policy without its own spread
    causal_interval: int | None = None  # env steps between the weights' rows
    causal_samples: int | None = None  # N_c of weights computed post hoc
    causal_method: str | None = None
    causal_prior: str | None = None
    causal_bootstrap: int | None = None
    causal_ci_level: float | None = None
    eval_episodes: int | None = None
    obs_stats: str | None = None  # the file of observation statistics its policies read
    # What its steps count: environment steps of the source's training, or a dataset's order.
    step_unit: str = "environment steps"

    def __post_init__(self) -> None:
        object.__setattr__(self, "source_files", tuple(self.source_files))
        if not isinstance(self.source, str) or not isinstance(self.provenance, str):
            raise ValueError("an imported run names its source and its provenance in words")
        for name in ("causal_interval", "causal_samples", "eval_episodes", "causal_bootstrap"):
            value = getattr(self, name)
            if value is not None and (not isinstance(value, int) or isinstance(value, bool)):
                raise ValueError(f"{name} must be a whole number, got {value!r}")
            if value is not None and value < (name == "causal_bootstrap"):
                raise ValueError(f"{name} must be positive, got {value}")
        noise = self.exploration_noise
        if noise is not None and (not isinstance(noise, (int, float)) or isinstance(noise, bool)):
            raise ValueError(f"exploration_noise must be a number, got {noise!r}")
        options = self.policy_task_options
        if options is not None and not isinstance(options, dict):
            raise ValueError(f"policy_task_options must be a dict, got {options!r}")

    @property
    def preset(self) -> None:
        """An import was trained with no preset of ours."""
        return None

    @property
    def total_steps(self) -> None:
        """An import records no planned budget."""
        return None

    def task_options(self, *, evaluation: bool = False) -> dict[str, Any]:
        """`envs.make` arguments of the task its policies act in (an importer records one task
        for training and evaluation). ValueError where it recorded none (an ACE csv)."""
        if self.policy_task_options is None:
            raise ValueError(f"the {self.source} import has no task to replay its policies in")
        return dict(self.policy_task_options)

    def to_dict(self) -> dict[str, Any]:
        values = dataclasses.asdict(self)
        values["source_files"] = list(self.source_files)
        return values

    @classmethod
    def from_dict(cls, values: dict[str, Any], *, algo: str) -> ImportedRunConfig:
        """From `to_dict()` (run.json), and from the untyped dicts importers wrote before this
        class existed: their `task_options`, `source_file` and `sb3_algo` keys, no provenance
        (then "imported from <source>"), and ACE's weights, which ACE applied, unmarked. A run
        without a source was trained by an algorithm not registered here (an extension's, not
        loaded): its provenance says so."""
        values = dict(values)
        legacy_names = {"task_options": "policy_task_options", "sb3_algo": "source_algo"}
        for old, new in legacy_names.items():
            if old in values:
                values.setdefault(new, values.pop(old))
        if "source_file" in values:
            values.setdefault("source_files", [Path(values.pop("source_file")).name])
        if "source" not in values:  # every importer names one: a trainer's run, unknown here
            values["source"] = f"an algorithm not registered here ({algo})"
            values["provenance"] = (
                f"trained by {algo}, an algorithm not registered in this installation "
                "(agents/algorithms.py): its training configuration is not read"
            )
        values.setdefault("provenance", f"imported from {values['source']}")
        values.setdefault("weights_applied", values["source"] == ACE_CSV_SOURCE)
        # Facts a newer importer records that this version does not read are left out.
        known = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in values.items() if k in known})


# The source an ACE causal_weight.csv import names (`importers/ace.py`).
ACE_CSV_SOURCE = "ACE causal_weight.csv"


class RunContract(Protocol):
    """What every reader asks of a run, whether trained here (`TrainConfig`) or imported
    (`ImportedRunConfig`); `Run.contract` is one of the two."""

    preset: str | None
    provenance: str | None
    step_unit: str
    total_steps: int | None
    causal_interval: int | None
    eval_episodes: int | None

    @property
    def weights_applied(self) -> bool: ...

    @property
    def exploration_noise(self) -> float | None: ...

    def task_options(self, *, evaluation: bool = False) -> dict[str, Any]: ...

    def to_dict(self) -> dict[str, Any]: ...


# The earlier single warm-up value (random actions and no update for 5000 steps), Meta-World's
# own 500-step episodes and a configuration re-drawn every episode.
_LEGACY_TRAIN = {
    "metaworld_episode_steps": METAWORLD_SUITE_EPISODE_STEPS,
    "random_steps": 5000,
    "learning_starts": 5000,
    "task_variation": "per-episode",
}
_FAST_SAC = {"hidden_sizes": [256, 256, 256], "batch_size": 256}
_FAST_TD3 = {"hidden_sizes": [256, 256], "batch_size": 256}

# A preset sets the TrainConfig fields under "train" and the agent fields under each algorithm's
# `preset_family` ("sac" for CAC and SAC, "td3"); everything else, and every field of a family a
# preset does not name, keeps the paper's value (the dataclass defaults).
PRESETS: dict[str, dict[str, dict[str, Any]]] = {
    # Table 1 exactly (hidden 512, batch 512, lr 3e-4, gamma 0.99, tau 0.005, 1 update per step,
    # value target interval 2, N_c = I = 5000); the ACE code where Table 1 is silent (10000
    # random steps, updates from one batch on, one Meta-World configuration per seed).
    "paper": {"train": {}, "sac": {}, "td3": {}},
    # For a 2-core CPU: `paper` at half width and batch (the update is per-op-overhead bound at
    # 256 and runs about twice as fast). Nothing else differs.
    "fast": {"train": {}, "sac": _FAST_SAC, "td3": _FAST_TD3},
    # This project's settings before it followed the ACE code (pytorch_sac-style backbone:
    # 2 ReLU layers, alpha from 0.1, actor every update, tanh-squashed log std in [-5, 2], bf16 Q
    # heads; Meta-World's own 500-step episodes), kept so those results can be re-run.
    "pytorch-sac": {
        "train": _LEGACY_TRAIN,
        "sac": LEGACY_SAC_FIELDS,
        "td3": {"critic_head_fp32": False},
    },
    "pytorch-sac-fast": {
        "train": _LEGACY_TRAIN,
        "sac": {**LEGACY_SAC_FIELDS, "hidden_sizes": [256, 256], "batch_size": 256},
        "td3": {**_FAST_TD3, "critic_head_fp32": False},
    },
}


def preset_values(preset: str, algo: str) -> dict[str, Any]:
    """The TrainConfig fields `preset` sets for `algo`, its agent fields under "agent"."""
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; choose from {sorted(PRESETS)}")
    entry = PRESETS[preset]
    return {**entry["train"], "agent": dict(entry.get(algorithm(algo).preset_family, {}))}


def preset_config(preset: str, **overrides: Any) -> TrainConfig:
    """The preset's TrainConfig with `overrides` applied (None values are ignored)."""
    algo = overrides.get("algo") or "cac"
    values: dict[str, Any] = {"preset": preset, **preset_values(preset, algo)}
    agent_overrides = overrides.pop("agent", None) or {}
    if not isinstance(agent_overrides, dict):
        agent_overrides = agent_overrides.to_dict()
    values.update({k: v for k, v in overrides.items() if v is not None})
    values["agent"] = {
        **values["agent"],
        **{k: v for k, v in agent_overrides.items() if v is not None},
    }
    return TrainConfig(**values)
