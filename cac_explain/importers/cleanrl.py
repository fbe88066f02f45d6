"""CleanRL's saved models as a run: causal weights computed post hoc, for agents trained with
CleanRL's single-file scripts.

What CleanRL saves, read in its scripts (vwxyzjn/cleanrl):

* `cleanrl/td3_continuous_action.py`: with `--save-model`, once after training,
  `torch.save((actor.state_dict(), qf1.state_dict(), qf2.state_dict()),
  f"runs/{run_name}/{exp_name}.cleanrl_model")`. Its `Actor` is `fc1`, `fc2` (ReLU) and
  `fc_mu`, acting as `tanh(fc_mu(x)) * action_scale + action_bias`, the two buffers being the
  half-range and the middle of the env's action box; each `QNetwork` is `fc1`, `fc2`, `fc3` on
  the observation and action. It explores with `actor(obs) + N(0, action_scale *
  exploration_noise)`, clipped to the bounds, on the raw observations of
  `RecordEpisodeStatistics(gym.make(env_id))`.
* `cleanrl/ddpg_continuous_action.py`: the same `Actor` and `QNetwork`, saved as
  `(actor.state_dict(), qf1.state_dict())`.
* `cleanrl_utils/evals/td3_eval.py`: how CleanRL reads its file back: an unrestricted torch
  load of the path into `actor_params, qf1_params, qf2_params`, loaded into those classes (which
  this importer never does: it reads with `weights_only=True`).
* `cleanrl/ppo_continuous_action.py`: `torch.save(agent.state_dict(), ...)`. Its `Agent` holds
  `critic` and `actor_mean` (each `nn.Sequential` of three Linear layers with Tanh between) and
  `actor_logstd` (a parameter of shape (1, act)); it acts with `Normal(actor_mean(x),
  exp(actor_logstd))`, through `FlattenObservation`, `RecordEpisodeStatistics`, `ClipAction`
  (the draw clipped to the action bounds), `NormalizeObservation` and a `TransformObservation`
  clipping to +-10 (`NormalizeReward` and `TransformReward` touch only the reward it learns
  from). `NormalizeObservation`'s running statistics live in the env and are not saved.
* `cleanrl/sac_continuous_action.py` saves no model at all.

Each file is read with `torch.load(weights_only=True)`, which unpickles nothing but tensors and
plain containers; its layout (the tuple's length, every state dict's keys and shapes) must be
one of the above or it is refused, saying why, before anything is written. The sizes come from
the shapes. Our policies act in [-1, 1], which the task maps linearly onto the suite's bounds:

* TD3 and DDPG: the actor is our deterministic policy (`fc1`, `fc2` the trunk, `fc_mu` the head,
  then tanh). The affine map after tanh cannot move into a head before it, so the buffers must
  describe the task's bounds (`action_bias -+ action_scale`), and then `tanh(fc_mu)` is already
  the task's action; otherwise the file is refused. Their rollouts add Gaussian noise of
  `exploration_noise` in [-1, 1] units, which is CleanRL's `action_scale * exploration_noise`.
* PPO: `actor_mean` is our clipped-Gaussian policy (Tanh trunk); the task's bounds are folded
  into its head and into `actor_logstd`, so its draws, clipped to [-1, 1], are CleanRL's draws
  clipped by `ClipAction`, in the task's units. It reads normalised observations: a PPO model is
  imported only with the statistics it saw (`obs_stats`, an `.npz` the user writes once in
  CleanRL's own process, docs/import.md), folded into the policy as `obs_mean`, `obs_scale`
  and `obs_clip`.

CleanRL saves one file after training, and neither it nor its name says at which step: each
file is given its step (`steps`, in the files' order), one timeline point per file. Each
policy is rolled out in the task for `N_c` steps, its causal weights fitted exactly as a CAC
run's causal step fits them (`causal.step.causal_step_record`, with the task's declared reward
terms where it has them), evaluated as our runs are, and saved in our checkpoint format, as the
SB3 import does (`importers/sb3.py`). The weights were never applied in training.
"""

from __future__ import annotations

import os
import re
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import torch

SUFFIX = ".cleanrl_model"
# The default `--exploration-noise` of CleanRL's TD3 and DDPG scripts.
DEFAULT_EXPLORATION_NOISE = 0.1
# ppo_continuous_action.py's make_env: `TransformObservation(env, lambda obs: np.clip(obs, -10,
# 10))` after `NormalizeObservation(env)`, whose epsilon it leaves at Gymnasium's default.
PPO_OBS_CLIP = 10.0
NORMALIZE_EPSILON = 1e-8
# The actor and critic of ddpg_continuous_action.py and td3_continuous_action.py.
ACTOR_KEYS = frozenset(
    {"fc1.weight", "fc1.bias", "fc2.weight", "fc2.bias", "fc_mu.weight", "fc_mu.bias",
     "action_scale", "action_bias"}
)  # fmt: skip
CRITIC_KEYS = frozenset(
    {"fc1.weight", "fc1.bias", "fc2.weight", "fc2.bias", "fc3.weight", "fc3.bias"}
)
# ppo_continuous_action.py's Agent: Linear layers at 0, 2 and 4 of each Sequential (Tanh between).
PPO_LINEAR_INDICES = (0, 2, 4)
PPO_KEYS = frozenset(
    {f"{net}.{i}.{part}" for net in ("actor_mean", "critic") for i in PPO_LINEAR_INDICES
     for part in ("weight", "bias")} | {"actor_logstd"}
)  # fmt: skip
# The tuple's length names the off-policy script that saved it.
TUPLE_ALGOS = {3: "td3", 2: "ddpg"}
SUPPORTED = "td3_continuous_action.py, ddpg_continuous_action.py, ppo_continuous_action.py"
OBS_STATS_EXPORT = (
    'rms = envs.envs[0].get_wrapper_attr("obs_rms"); '
    'np.savez(f"runs/{run_name}/obs_stats.npz", mean=rms.mean, var=rms.var)'
)


class CleanRLFormatError(ValueError):
    """A file that is not a CleanRL model we can read, and why."""


@dataclass(frozen=True)
class CleanRLModel:
    """A `.cleanrl_model` as read: the script that saved it and its actor in CleanRL's own units
    (TD3/DDPG: the buffers that map tanh's output onto the env's bounds; PPO: the Gaussian in
    the env's units, before `ClipAction`)."""

    path: Path
    algo: str  # "td3", "ddpg" or "ppo"
    obs_dim: int
    act_dim: int
    trunk: tuple[tuple[torch.Tensor, torch.Tensor], ...]  # (weight, bias) per hidden layer
    head: tuple[torch.Tensor, torch.Tensor]  # fc_mu, or actor_mean's last layer
    log_std: torch.Tensor | None  # PPO's actor_logstd, shape (act,)
    action_scale: torch.Tensor | None  # TD3/DDPG's buffers
    action_bias: torch.Tensor | None


def file_label(path: str | os.PathLike[str]) -> str:
    """How the run names a file it read: its folder (CleanRL's `runs/{run_name}`) and its name,
    since every model of one script has the same file name."""
    path = Path(path).resolve()
    return f"{path.parent.name}/{path.name}"


def _load_reason(error: Exception) -> str:
    """The one line of torch's weights-only refusal that says what the file holds (its message
    otherwise runs to paragraphs, including advice to load it unsafely)."""
    text = str(error)
    found = re.search(r"WeightsUnpickler error:\s*(.+)", text)
    reason = found.group(1) if found else (text.strip().splitlines() or [type(error).__name__])[0]
    return reason.split(". Please")[0].strip()


def load_model_file(path: Path) -> Any:
    """The file's tensors and containers, unpickling nothing else (`weights_only=True`)."""
    import torch

    if not path.is_file():
        raise CleanRLFormatError(f"{path}: no such file")
    if path.suffix != SUFFIX:
        raise CleanRLFormatError(f"{path}: not a {SUFFIX} file (CleanRL's --save-model writes one)")
    try:
        with warnings.catch_warnings():
            # A bare pickle (not torch's zip) draws a warning about its protocol before the
            # refusal below, which says all there is to say about the file.
            warnings.filterwarnings("ignore", "Detected pickle protocol", UserWarning)
            return torch.load(path, weights_only=True, map_location="cpu")
    except Exception as error:  # weights_only refuses any other pickled object: say which
        raise CleanRLFormatError(
            f"{path}: not a file of tensors, never unpickled here ({_load_reason(error)})"
        ) from error


def _state_dict(value: Any, path: Path, what: str) -> dict[str, torch.Tensor]:
    import torch

    if not isinstance(value, Mapping):
        raise CleanRLFormatError(f"{path}: {what} is a {type(value).__name__}, not a state dict")
    for key, tensor in value.items():
        if not isinstance(key, str) or not isinstance(tensor, torch.Tensor):
            raise CleanRLFormatError(f"{path}: {what} holds {key!r}, which is not a tensor")
        if not tensor.is_floating_point() or not torch.isfinite(tensor).all():
            raise CleanRLFormatError(f"{path}: {what}'s {key} is not finite floating point")
    return {key: tensor.float() for key, tensor in value.items()}


def _keys_are(tensors: dict[str, Any], expected: frozenset[str], path: Path, what: str) -> None:
    missing, extra = sorted(expected - set(tensors)), sorted(set(tensors) - expected)
    differences = []
    if missing:
        differences.append(f"missing {', '.join(missing)}")
    if extra:
        differences.append(f"unexpected {', '.join(extra)}")
    if differences:
        raise CleanRLFormatError(f"{path}: {what} is not CleanRL's ({'; '.join(differences)})")


def _linear_layers(
    tensors: dict[str, torch.Tensor],
    names: Sequence[str],
    fan_in: int | None,
    path: Path,
    what: str,
) -> list[tuple[torch.Tensor, torch.Tensor]]:
    """The (weight, bias) of the Linear layers `names`, each taking the previous one's output;
    the first takes `fan_in` inputs (None: as many as its weight has)."""
    layers = []
    for name in names:
        weight, bias = tensors[f"{name}.weight"], tensors[f"{name}.bias"]
        if fan_in is None and weight.dim() == 2:
            fan_in = int(weight.shape[1])
        if weight.dim() != 2 or weight.shape[1] != fan_in or bias.shape != weight.shape[:1]:
            raise CleanRLFormatError(
                f"{path}: {what}'s {name} has weight {tuple(weight.shape)} and bias "
                f"{tuple(bias.shape)}, not a Linear layer from {fan_in} inputs"
            )
        layers.append((weight, bias))
        fan_in = int(weight.shape[0])
    return layers


def _read_off_policy(entries: Sequence[Any], path: Path) -> CleanRLModel:
    """TD3's (actor, qf1, qf2) or DDPG's (actor, qf1)."""
    algo = TUPLE_ALGOS[len(entries)]
    actor = _state_dict(entries[0], path, "its actor")
    if {"fc_mean.weight", "fc_logstd.weight"} <= set(actor):
        raise CleanRLFormatError(
            f"{path}: a SAC actor (fc_mean, fc_logstd), which CleanRL's sac_continuous_action.py "
            f"never saves; supported: the models of {SUPPORTED}"
        )
    _keys_are(actor, ACTOR_KEYS, path, f"its actor (the {algo.upper()} Actor's keys)")
    *trunk, head = _linear_layers(actor, ("fc1", "fc2", "fc_mu"), None, path, "its actor")
    obs_dim = int(trunk[0][0].shape[1])
    act_dim = int(head[0].shape[0])
    for buffer in ("action_scale", "action_bias"):
        if actor[buffer].shape != (act_dim,):
            raise CleanRLFormatError(
                f"{path}: its actor's {buffer} has shape {tuple(actor[buffer].shape)}, not "
                f"({act_dim},)"
            )
    for index, entry in enumerate(entries[1:], start=1):
        critic = _state_dict(entry, path, f"qf{index}")
        _keys_are(critic, CRITIC_KEYS, path, f"qf{index} (the QNetwork's keys)")
        *_, out = _linear_layers(
            critic, ("fc1", "fc2", "fc3"), obs_dim + act_dim, path, f"qf{index}"
        )
        if out[0].shape[0] != 1:
            raise CleanRLFormatError(f"{path}: qf{index} gives {out[0].shape[0]} values, not Q")
    return CleanRLModel(
        path, algo, obs_dim, act_dim, tuple(trunk), head, None,
        actor["action_scale"], actor["action_bias"],
    )  # fmt: skip


def _read_ppo(value: Mapping[str, Any], path: Path) -> CleanRLModel:
    """ppo_continuous_action.py's `Agent.state_dict()`."""
    tensors = _state_dict(value, path, "its agent")
    _keys_are(tensors, PPO_KEYS, path, "its agent (the PPO Agent's keys)")
    names = [f"actor_mean.{i}" for i in PPO_LINEAR_INDICES]
    *trunk, head = _linear_layers(tensors, names, None, path, "its actor_mean")
    obs_dim = int(trunk[0][0].shape[1])
    act_dim = int(head[0].shape[0])
    if tensors["actor_logstd"].shape != (1, act_dim):
        raise CleanRLFormatError(
            f"{path}: its actor_logstd has shape {tuple(tensors['actor_logstd'].shape)}, not "
            f"(1, {act_dim})"
        )
    critic = [f"critic.{i}" for i in PPO_LINEAR_INDICES]
    *_, out = _linear_layers(tensors, critic, obs_dim, path, "its critic")
    if out[0].shape[0] != 1:
        raise CleanRLFormatError(f"{path}: its critic gives {out[0].shape[0]} values, not one")
    return CleanRLModel(
        path, "ppo", obs_dim, act_dim, tuple(trunk), head, tensors["actor_logstd"][0], None, None
    )


def read_model(path: str | os.PathLike[str]) -> CleanRLModel:
    """One `.cleanrl_model` as a `CleanRLModel` (CleanRLFormatError, saying why, for anything
    else)."""
    path = Path(path)
    value = load_model_file(path)
    if isinstance(value, Mapping) and "actor_logstd" in value:
        return _read_ppo(value, path)
    if isinstance(value, (tuple, list)) and len(value) in TUPLE_ALGOS:
        return _read_off_policy(value, path)
    shape = type(value).__name__
    if isinstance(value, (tuple, list, Mapping)):
        shape += f" of {len(value)} entries"
    raise CleanRLFormatError(
        f"{path}: {shape}, not a layout CleanRL saves; supported: the models of {SUPPORTED} "
        "(sac_continuous_action.py saves none)"
    )


def read_obs_stats(path: str | os.PathLike[str], obs_dim: int) -> dict[str, Any]:
    """`NormalizeObservation`'s statistics from the `.npz` of `OBS_STATS_EXPORT` (loaded with
    `allow_pickle=False`): `mean` and `var`, and `epsilon` and `clip_obs` where a script changed
    CleanRL's; the policy's `obs_mean`, `obs_scale` and `obs_clip`."""
    try:
        with np.load(path, allow_pickle=False) as stats:
            mean, var = (np.asarray(stats[key], dtype=np.float64) for key in ("mean", "var"))
            epsilon = float(stats["epsilon"]) if "epsilon" in stats else NORMALIZE_EPSILON
            clip = float(stats["clip_obs"]) if "clip_obs" in stats else PPO_OBS_CLIP
    except (OSError, KeyError, ValueError) as error:
        raise CleanRLFormatError(
            f"{path}: not NormalizeObservation's mean and var ({error})"
        ) from error
    if mean.shape != (obs_dim,) or var.shape != (obs_dim,):
        raise CleanRLFormatError(f"{path}: statistics of shape {mean.shape}, not ({obs_dim},)")
    if not (np.isfinite(mean).all() and np.isfinite(var).all() and (var >= 0).all()):
        raise CleanRLFormatError(f"{path}: statistics that are not finite, or a negative var")
    return {"mean": mean, "scale": 1.0 / np.sqrt(var + epsilon), "clip": clip}


def policy_parts(
    model: CleanRLModel,
    low: np.ndarray,
    high: np.ndarray,
    task_id: str,
    obs_stats: dict[str, Any] | None = None,
) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """Our `Policy`'s state dict and config for `model`, acting in [-1, 1] as the task maps
    that onto the suite's bounds [`low`, `high`]."""
    import torch

    if model.log_std is None:  # TD3, DDPG: tanh's output is ours where the buffers are the task's
        scale, bias = (t.double().numpy() for t in (model.action_scale, model.action_bias))
        if scale.shape != low.shape or not (
            np.allclose(bias - scale, low) and np.allclose(bias + scale, high)
        ):
            raise CleanRLFormatError(
                f"{model.path}: action bounds {(bias - scale).tolist()} .. "
                f"{(bias + scale).tolist()} (action_bias -+ action_scale); {task_id} has "
                f"{low.tolist()} .. {high.tolist()}"
            )
        head_weight, head_bias = model.head
        extra: dict[str, torch.Tensor] = {}
        distribution, activation = "deterministic", "relu"
    else:
        if not (np.isfinite(low).all() and np.isfinite(high).all()):
            raise CleanRLFormatError(
                f"{model.path}: {task_id} has unbounded actions; ClipAction clips to finite ones"
            )
        # a = (a_env - middle) / half: the same increasing map for the mean, the draws and the
        # clip bounds, so clipping to [-1, 1] after it is ClipAction's clip before it.
        half = torch.as_tensor((high - low) / 2.0, dtype=torch.float32)
        middle = torch.as_tensor((high + low) / 2.0, dtype=torch.float32)
        weight, bias = model.head
        head_weight, head_bias = weight / half[:, None], (bias - middle) / half
        extra = {"log_std": model.log_std - torch.log(half)}
        distribution, activation = "clipped_gaussian", "tanh"
    tensors: dict[str, torch.Tensor] = {}
    for index, (weight, bias) in enumerate(model.trunk):
        tensors[f"trunk.{2 * index}.weight"], tensors[f"trunk.{2 * index}.bias"] = weight, bias
    tensors["head.weight"], tensors["head.bias"] = head_weight, head_bias
    tensors.update(extra)
    hidden = [int(weight.shape[0]) for weight, _ in model.trunk]
    config: dict[str, Any] = {
        "algo": f"cleanrl-{model.algo}",
        "obs_dim": model.obs_dim,
        "act_dim": model.act_dim,
        "hidden_sizes": hidden,
        "activations": [activation] * len(hidden),
        "distribution": distribution,
    }
    if obs_stats is not None:
        tensors["obs_mean"] = torch.as_tensor(obs_stats["mean"], dtype=torch.float32)
        tensors["obs_scale"] = torch.as_tensor(obs_stats["scale"], dtype=torch.float32)
        config["obs_clip"] = obs_stats["clip"]
    return {k: v.contiguous() for k, v in tensors.items()}, config


def import_cleanrl(
    models: Sequence[str | os.PathLike[str]],
    run_dir: str | os.PathLike[str],
    *,
    task_id: str,
    steps: Sequence[int],
    seed: int = 0,
    causal_samples: int | None = None,
    eval_episodes: int | None = None,
    exploration_noise: float = DEFAULT_EXPLORATION_NOISE,
    obs_stats: Sequence[str | os.PathLike[str]] = (),
    progress: Callable[[int, int, int], None] | None = None,
) -> Path:
    """Write the CleanRL models `models` (`.cleanrl_model` files) as a new run in `run_dir`.

    `steps`: the env step each model was saved at, in the order of `models` (CleanRL records
    none). Every model must come from one script and match the task's observation size (and,
    for TD3 and DDPG, its action bounds). `obs_stats`: for PPO, one `.npz` per model in the same
    order (`OBS_STATS_EXPORT`); TD3 and DDPG take none. `causal_samples` (N_c), the causal
    method, prior and bootstrap, and `eval_episodes` default to the `paper` preset's;
    `exploration_noise` is the rollouts' noise of a TD3 or DDPG actor, in [-1, 1] units
    (CleanRL's `--exploration-noise`). `progress(done, total, step)` is told before each model.
    Everything is checked before the run directory is made."""
    from cac_explain.agents import Policy
    from cac_explain.causal.direct_lingam import torch_threads
    from cac_explain.causal.terms import offers_term_fits
    from cac_explain.envs import make
    from cac_explain.importers.policies import record_policy
    from cac_explain.runs import RunWriter
    from cac_explain.runs.config import ImportedRunConfig, preset_config

    if not models:
        raise CleanRLFormatError("no models named")
    if len(steps) != len(models):
        raise CleanRLFormatError(
            f"{len(models)} models and {len(steps)} steps: CleanRL saves no step, so each model "
            "needs its own (--steps, in the models' order)"
        )
    if any(isinstance(s, bool) or not isinstance(s, int) or s < 0 for s in steps):
        raise CleanRLFormatError(f"steps must be whole numbers >= 0, got {list(steps)}")
    if len(set(steps)) != len(steps):
        raise CleanRLFormatError(f"two models share a step: {list(steps)}")
    read = [read_model(path) for path in models]
    algos = sorted({model.algo for model in read})
    if len(algos) > 1:
        raise CleanRLFormatError(f"models of several scripts ({algos}): import one run at a time")
    (algo,) = algos
    if algo == "ppo" and len(obs_stats) != len(read):
        raise CleanRLFormatError(
            f"{read[0].path}: CleanRL's PPO acts on NormalizeObservation's normalised "
            "observations, whose statistics it does not save; write them in its process "
            f"({OBS_STATS_EXPORT}) and pass one --obs-stats per model (given "
            f"{len(obs_stats)} for {len(read)})"
        )
    if algo != "ppo" and obs_stats:
        raise CleanRLFormatError(
            f"{read[0].path}: CleanRL's {algo.upper()} acts on raw observations; --obs-stats is "
            "for PPO models"
        )
    preset = preset_config("paper", task_id=task_id, seed=seed)
    samples = causal_samples or preset.causal_samples
    episodes = eval_episodes or preset.eval_episodes
    options = preset.task_options()
    task = make(task_id, **options)
    eval_task = make(task_id, **preset.task_options(evaluation=True))
    try:
        obs_dim = task.observation_space.shape[0]
        low, high = task.suite_action_bounds
        stats = [read_obs_stats(p, obs_dim) for p in obs_stats] or [None] * len(read)
        policies = []
        for model, normalizer in zip(read, stats, strict=True):
            if model.obs_dim != obs_dim:
                raise CleanRLFormatError(
                    f"{model.path}: observations of {model.obs_dim} dimensions; {task_id} has "
                    f"{obs_dim}"
                )
            if model.act_dim != low.shape[0]:
                raise CleanRLFormatError(
                    f"{model.path}: actions of {model.act_dim} dimensions; {task_id} has "
                    f"{low.shape[0]}"
                )
            policies.append(policy_parts(model, low, high, task_id, normalizer))
        # The trainer's rule: a task's declared terms are fitted where the causal step offers
        # them (not under ACE's raw computation, not DAGMA).
        declared = (
            task.reward_terms
            if offers_term_fits(preset.causal_method, preset.causal_prior)
            else None
        )
        # The files in the timeline's order, each model's statistics beside it.
        order = sorted(range(len(read)), key=lambda i: steps[i])
        stats_labels = [file_label(obs_stats[i]) for i in order if obs_stats]
        config = ImportedRunConfig(
            source="CleanRL",
            provenance="imported from CleanRL, weights computed post hoc from each model's own "
            "rollouts (not applied in training)",
            source_algo=algo,
            source_files=tuple(file_label(read[i].path) for i in order),
            causal_samples=samples,
            causal_method=preset.causal_method,
            causal_prior=preset.causal_prior,
            causal_bootstrap=preset.causal_bootstrap,
            causal_ci_level=preset.causal_ci_level,
            eval_episodes=episodes,
            exploration_noise=exploration_noise,
            policy_task_options=options,
            obs_stats=", ".join(stats_labels) or None,
        )
        with (
            RunWriter.create(
                run_dir,
                task_id=task_id,
                algo=f"cleanrl-{algo}",
                config=config.to_dict(),
                seed=seed,
                action_names=list(task.action_names),
                observation_names=list(task.observation_names),
                reward_terms=None if declared is None else declared.to_record(),
            ) as writer,
            torch_threads(1),
        ):
            for done, index in enumerate(order):
                step = steps[index]
                if progress is not None:
                    progress(done, len(order), step)
                tensors, policy_config = policies[index]
                policy = Policy.from_state_dict(tensors, policy_config)
                record_policy(
                    writer, policy, step, task=task, eval_task=eval_task, settings=preset,
                    samples=samples, episodes=episodes, seed=seed,
                    exploration_noise=exploration_noise, terms=declared,
                )  # fmt: skip
    finally:
        task.close()
        eval_task.close()
    return Path(run_dir)
