"""Stable-Baselines3 checkpoints as a run: causal weights computed post hoc, for agents trained
elsewhere.

SB3's `CheckpointCallback` leaves `rl_model_<steps>_steps.zip` files over training. For each one
(SAC, TD3 or PPO with continuous actions) this module loads the policy **without unpickling
anything**, rolls it out in our task for `N_c` steps (SAC: its squashed Gaussian; PPO: its
Gaussian clipped to the action bounds, as SB3 acts; TD3: its actor plus Gaussian noise of a
stated scale), fits the causal weights exactly as a CAC run's causal step
does (`causal.step.causal_step_record`: the same method, prior and bootstrap intervals),
evaluates the deterministic policy as our runs are evaluated, and writes a run directory: one
timeline and one eval record per checkpoint, and the policy in our checkpoint format, so the
dashboard, the exports, the stage detector, the scene and the interventional check read it as
they read any run. The weights were never applied in training (`applied: false`).

An SB3 zip holds `policy.pth` (a plain state dict, read with `torch.load(weights_only=True)`, as
SB3 itself reads it) and a `data` JSON in which the classes, spaces and schedules are
cloudpickles, each beside plain JSON or string forms of its attributes. Only those plain forms
are read: the policy class's module names the algorithm, the spaces' `_shape`, `low` and `high`
strings their bounds; the network's sizes come from the state dict's shapes. A custom activation
(pickled inside `policy_kwargs`) is recognised from the pickle's opcodes, disassembled with
`pickletools` and never executed.
"""

from __future__ import annotations

import io
import json
import os
import pickletools
import re
import zipfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

# The module of each supported policy class, as the `data` JSON's plain `__module__` names it.
POLICY_MODULES = {
    "stable_baselines3.sac.policies": "sac",
    "stable_baselines3.td3.policies": "td3",
    # PPO's and A2C's policy; only PPO's data holds `clip_range`.
    "stable_baselines3.common.policies": "ppo",
}
SUPPORTED = ("sac", "td3", "ppo")
# SB3's SAC actor clamps its log std into these (stable_baselines3/sac/policies.py).
SAC_LOG_STD_MIN, SAC_LOG_STD_MAX = -20.0, 2.0
# SB3's activation classes (torch.nn) and our names for them.
ACTIVATIONS = {"ReLU": "relu", "ELU": "elu", "Tanh": "tanh"}
# The default `activation_fn`: ReLU for SAC's and TD3's policies, Tanh for PPO's.
DEFAULT_ACTIVATIONS = {"sac": "ReLU", "td3": "ReLU", "ppo": "Tanh"}
DEFAULT_TD3_NOISE = 0.1
STEPS_IN_NAME = re.compile(r"_(\d+)_steps\.zip$")


class SB3FormatError(ValueError):
    """A file that is not an SB3 checkpoint we can read, and why."""


@dataclass(frozen=True)
class SB3Checkpoint:
    """What an SB3 zip gives without unpickling: the algorithm, the step, the spaces' sizes and
    bounds, and the policy as our `Policy` config and state dict."""

    path: Path
    algo: str  # "sac" or "td3"
    step: int
    obs_dim: int
    action_low: np.ndarray
    action_high: np.ndarray
    policy_config: dict[str, Any]
    policy_tensors: dict[str, Any]


VECNORMALIZE_EXPORT = (
    "venv = VecNormalize.load('vecnormalize.pkl', env); "
    "np.savez('obs_stats.npz', mean=venv.obs_rms.mean, var=venv.obs_rms.var, "
    "epsilon=venv.epsilon, clip_obs=venv.clip_obs)"
)


def checkpoint_files(
    sources: Sequence[str | os.PathLike[str]], *, obs_stats_given: bool = False
) -> list[Path]:
    """The `.zip` checkpoints named or found (one level deep) in `sources`, each once.
    `CheckpointCallback`'s replay-buffer and VecNormalize `.pkl` files are not read. A
    VecNormalize file beside the checkpoints means the policy expects normalised observations,
    whose statistics SB3 stores only as a pickle: refused unless they are given as an `.npz`."""
    found: list[Path] = []
    for source in map(Path, sources):
        if source.is_dir():
            normalizers = sorted(source.glob("*vecnormalize*.pkl"))
            if normalizers and not obs_stats_given:
                raise SB3FormatError(
                    f"{normalizers[0]}: these checkpoints were trained under VecNormalize, whose "
                    "observation statistics SB3 keeps only in a pickle (not read here); export "
                    f"them once with SB3 ({VECNORMALIZE_EXPORT}) and pass --obs-stats "
                    "obs_stats.npz"
                )
            found.extend(sorted(source.glob("*.zip")))
        elif source.suffix == ".zip" and source.is_file():
            found.append(source)
        else:
            raise SB3FormatError(f"{source}: neither a folder of SB3 checkpoints nor a .zip")
    unique = list(dict.fromkeys(path.resolve() for path in found))
    if not unique:
        raise SB3FormatError(f"no .zip checkpoints in {', '.join(map(str, sources))}")
    return unique


def read_obs_stats(path: str | os.PathLike[str], obs_dim: int) -> dict[str, Any]:
    """VecNormalize's observation statistics from the `.npz` of `VECNORMALIZE_EXPORT` (loaded
    with `allow_pickle=False`): the policy's `obs_mean`, `obs_scale` and `obs_clip`."""
    try:
        with np.load(path, allow_pickle=False) as stats:
            mean, var = (np.asarray(stats[key], dtype=np.float64) for key in ("mean", "var"))
            epsilon = float(stats["epsilon"]) if "epsilon" in stats else 1e-8
            clip = float(stats["clip_obs"]) if "clip_obs" in stats else 10.0
    except (OSError, KeyError, ValueError) as error:
        raise SB3FormatError(
            f"{path}: not the observation statistics of VecNormalize ({error})"
        ) from error
    if mean.shape != (obs_dim,) or var.shape != (obs_dim,) or (var < 0).any():
        raise SB3FormatError(f"{path}: statistics of shape {mean.shape}, not ({obs_dim},)")
    return {"mean": mean, "scale": 1.0 / np.sqrt(var + epsilon), "clip": clip}


def _plain(data: dict[str, Any], key: str) -> Any:
    """An entry of the `data` JSON, never its cloudpickle (`:serialized:`)."""
    value = data.get(key)
    if isinstance(value, dict):
        value = {k: v for k, v in value.items() if k != ":serialized:"}
    return value


def _box(
    data: dict[str, Any], key: str, path: Path
) -> tuple[tuple[int, ...], np.ndarray, np.ndarray]:
    space = _plain(data, key)
    if not isinstance(space, dict) or "Box" not in str(space.get(":type:")):
        raise SB3FormatError(f"{path}: {key} is not a Box space (continuous actions only)")
    try:
        shape = tuple(int(n) for n in space["_shape"])
        low, high = (
            np.array(str(space[bound]).strip("[]").split(), dtype=np.float64).reshape(shape)
            for bound in ("low", "high")
        )
    except (KeyError, TypeError, ValueError) as error:
        raise SB3FormatError(
            f"{path}: {key}'s shape and bounds exist only as a pickle ({error})"
        ) from error
    return shape, low, high


def _activation(data: dict[str, Any], path: Path, algo: str) -> str:
    """The policy's activation: from `policy_kwargs` as plain JSON, or named by a GLOBAL opcode
    of its pickle (read with `pickletools.genops`, which executes nothing)."""
    default = ACTIVATIONS[DEFAULT_ACTIVATIONS[algo]]
    kwargs = data.get("policy_kwargs")
    if not isinstance(kwargs, dict):
        return default
    serialized = kwargs.get(":serialized:")
    if serialized is None:
        name = kwargs.get("activation_fn")
        return default if name is None else ACTIVATIONS.get(str(name).rpartition(".")[2], default)
    import base64

    strings: list[str] = []
    try:
        for opcode, argument, _ in pickletools.genops(base64.b64decode(serialized)):
            if opcode.name in ("GLOBAL", "INST") and isinstance(argument, str):
                strings.extend(argument.split())
            elif isinstance(argument, str):
                strings.append(argument)
    except Exception as error:  # a damaged pickle: say so, never load it
        raise SB3FormatError(f"{path}: policy_kwargs is an unreadable pickle ({error})") from error
    named = [ACTIVATIONS[s] for s in strings if s in ACTIVATIONS]
    if len(set(named)) > 1:
        raise SB3FormatError(f"{path}: policy_kwargs names several activations {set(named)}")
    return named[0] if named else default


def _linear_stack(tensors: dict[str, Any], prefix: str) -> list[tuple[Any, Any]]:
    """The (weight, bias) of each Linear layer under `prefix` (an nn.Sequential), in order."""
    indices = sorted(
        int(match.group(1))
        for key in tensors
        if (match := re.fullmatch(re.escape(prefix) + r"\.(\d+)\.weight", key))
    )
    return [(tensors[f"{prefix}.{i}.weight"], tensors[f"{prefix}.{i}.bias"]) for i in indices]


def read_checkpoint(path: str | os.PathLike[str]) -> SB3Checkpoint:
    """One SB3 zip as an `SB3Checkpoint` (SB3FormatError, saying why, for anything else)."""
    import torch

    path = Path(path)
    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data"))
            policy_bytes = archive.read("policy.pth")
    except (zipfile.BadZipFile, KeyError, ValueError, OSError) as error:
        raise SB3FormatError(f"{path}: not an SB3 checkpoint zip ({error})") from error
    if not isinstance(data, dict):
        raise SB3FormatError(f"{path}: its data is not a JSON object")
    policy_class = _plain(data, "policy_class")
    module = policy_class.get("__module__") if isinstance(policy_class, dict) else None
    if module not in POLICY_MODULES:
        raise SB3FormatError(
            f"{path}: a {module or 'unknown'} policy; supported: "
            f"{', '.join(s.upper() for s in SUPPORTED)} with continuous actions"
        )
    algo = POLICY_MODULES[module]
    if algo == "ppo" and "clip_range" not in data:
        raise SB3FormatError(
            f"{path}: an actor-critic policy without PPO's clip_range (A2C?); supported: "
            f"{', '.join(s.upper() for s in SUPPORTED)} with continuous actions"
        )
    if data.get("use_sde"):
        raise SB3FormatError(f"{path}: gSDE exploration (use_sde) is not supported")
    obs_shape, _, _ = _box(data, "observation_space", path)
    if len(obs_shape) != 1:
        raise SB3FormatError(f"{path}: observations of shape {obs_shape}; flat ones only")
    (act_dim,), low, high = _box(data, "action_space", path)
    try:
        tensors = torch.load(io.BytesIO(policy_bytes), weights_only=True, map_location="cpu")
    except Exception as error:  # weights_only refuses any pickled object: say so
        raise SB3FormatError(f"{path}: policy.pth is not a plain state dict ({error})") from error
    step_match = STEPS_IN_NAME.search(path.name)
    step = int(step_match.group(1)) if step_match else data.get("num_timesteps")
    if not isinstance(step, int) or isinstance(step, bool) or step < 0:
        raise SB3FormatError(f"{path}: no step in its name (`_<n>_steps.zip`) nor in its data")
    activation = _activation(data, path, algo)
    extra: dict[str, Any] = {}
    if algo == "ppo":
        trunk = _linear_stack(tensors, "mlp_extractor.policy_net")
        names = ("action_net.weight", "action_net.bias", "log_std")
        if any(name not in tensors for name in names):
            raise SB3FormatError(f"{path}: policy.pth has no PPO actor (action_net, log_std)")
        if not (np.isfinite(low).all() and np.isfinite(high).all()):
            raise SB3FormatError(f"{path}: unbounded actions; PPO's are clipped to finite bounds")
        # SB3 clips PPO's Gaussian draws to the action bounds; our policies act in [-1, 1],
        # which the task maps linearly onto those bounds. The same affine map folded into the
        # head gives our clipped Gaussian in [-1, 1]: a = scale * a_env + shift.
        scale = torch.as_tensor(2.0 / (high - low), dtype=torch.float32)
        shift = torch.as_tensor(-2.0 * low / (high - low) - 1.0, dtype=torch.float32)
        head_weight = scale[:, None] * tensors["action_net.weight"]
        head_bias = scale * tensors["action_net.bias"] + shift
        extra["log_std"] = tensors["log_std"] + torch.log(scale)
        distribution = "clipped_gaussian"
    elif algo == "sac":
        trunk = _linear_stack(tensors, "actor.latent_pi")
        heads = [
            (tensors.get(f"actor.{h}.weight"), tensors.get(f"actor.{h}.bias"))
            for h in ("mu", "log_std")
        ]
        if any(t is None for head in heads for t in head):
            raise SB3FormatError(f"{path}: policy.pth has no SAC actor (actor.mu, actor.log_std)")
        head_weight = torch.cat([heads[0][0], heads[1][0]])
        head_bias = torch.cat([heads[0][1], heads[1][1]])
        distribution = "tanh_gaussian"
    else:
        layers = _linear_stack(tensors, "actor.mu")
        if len(layers) < 1:
            raise SB3FormatError(f"{path}: policy.pth has no TD3 actor (actor.mu)")
        trunk, (head_weight, head_bias) = layers[:-1], layers[-1]
        distribution = "deterministic"
    ours: dict[str, Any] = {}
    for index, (weight, bias) in enumerate(trunk):
        ours[f"trunk.{2 * index}.weight"], ours[f"trunk.{2 * index}.bias"] = weight, bias
    ours["head.weight"], ours["head.bias"] = head_weight, head_bias
    ours.update(extra)
    hidden = [int(weight.shape[0]) for weight, _ in trunk]
    config = {
        "algo": algo,
        "obs_dim": int(obs_shape[0]),
        "act_dim": int(act_dim),
        "hidden_sizes": hidden,
        "activations": [activation] * len(hidden),
        "distribution": distribution,
        # Only SAC's head clamps its log std; the others carry the bounds unused.
        "log_std_min": SAC_LOG_STD_MIN,
        "log_std_max": SAC_LOG_STD_MAX,
        "log_std_bounds": "clamp",
    }
    return SB3Checkpoint(path, algo, step, int(obs_shape[0]), low, high, config, ours)


def import_sb3(
    sources: Sequence[str | os.PathLike[str]],
    run_dir: str | os.PathLike[str],
    *,
    task_id: str,
    seed: int = 0,
    causal_samples: int | None = None,
    eval_episodes: int | None = None,
    td3_noise: float = DEFAULT_TD3_NOISE,
    obs_stats: str | os.PathLike[str] | None = None,
    progress: Callable[[int, int, int], None] | None = None,
) -> Path:
    """Write the SB3 checkpoints in `sources` (folders or .zip files) as a new run in `run_dir`.

    Every checkpoint must come from one algorithm and match the task's observation size and
    action bounds. `causal_samples` (N_c), the causal method, prior and bootstrap, and
    `eval_episodes` default to the `paper` preset's. `obs_stats`: VecNormalize's observation
    statistics as an `.npz` (`VECNORMALIZE_EXPORT`), for agents trained under it.
    `progress(done, total, step)` is told before each checkpoint."""

    import torch

    from cac_explain.agents import Policy
    from cac_explain.causal.direct_lingam import torch_threads
    from cac_explain.causal.terms import offers_term_fits
    from cac_explain.envs import make, task_spec
    from cac_explain.importers.policies import record_policy
    from cac_explain.runs import RunWriter
    from cac_explain.runs.config import ImportedRunConfig, preset_config

    files = checkpoint_files(sources, obs_stats_given=obs_stats is not None)
    checkpoints = sorted((read_checkpoint(p) for p in files), key=lambda c: c.step)
    algos = {c.algo for c in checkpoints}
    if len(algos) > 1:
        raise SB3FormatError(
            f"checkpoints of several algorithms ({sorted(algos)}): import one run at a time"
        )
    steps = [c.step for c in checkpoints]
    if len(set(steps)) != len(steps):
        raise SB3FormatError(f"two checkpoints share a step: {steps}")
    algo = algos.pop()
    spec = task_spec(task_id)
    # The causal step's and the evaluation's settings, which no preset sets per algorithm.
    preset = preset_config("paper", task_id=task_id, seed=seed)
    samples = causal_samples or preset.causal_samples
    episodes = eval_episodes or preset.eval_episodes
    options = preset.task_options()
    task = make(task_id, **options)
    eval_task = make(task_id, **preset.task_options(evaluation=True))
    try:
        for checkpoint in checkpoints:
            if checkpoint.obs_dim != task.observation_space.shape[0]:
                raise SB3FormatError(
                    f"{checkpoint.path}: observations of {checkpoint.obs_dim} dimensions; "
                    f"{task_id} has {task.observation_space.shape[0]}"
                )
            low, high = task.suite_action_bounds
            if checkpoint.action_low.shape != low.shape or not (
                np.allclose(checkpoint.action_low, low)
                and np.allclose(checkpoint.action_high, high)
            ):
                raise SB3FormatError(
                    f"{checkpoint.path}: action bounds {checkpoint.action_low.tolist()} .. "
                    f"{checkpoint.action_high.tolist()}; {task_id} has {low.tolist()} .. "
                    f"{high.tolist()}"
                )
        normalizer = (
            None
            if obs_stats is None
            else read_obs_stats(obs_stats, task.observation_space.shape[0])
        )
        # The trainer's rule: a task's declared terms are fitted where the causal step offers
        # them (not under ACE's raw computation, not DAGMA).
        declared = (
            task.reward_terms
            if offers_term_fits(preset.causal_method, preset.causal_prior)
            else None
        )
        config = ImportedRunConfig(
            source="Stable-Baselines3",
            provenance="imported from Stable-Baselines3, weights computed post hoc from each "
            "checkpoint's own rollouts (not applied in training)",
            source_algo=algo,
            source_files=tuple(c.path.name for c in checkpoints),
            causal_samples=samples,
            causal_method=preset.causal_method,
            causal_prior=preset.causal_prior,
            causal_bootstrap=preset.causal_bootstrap,
            causal_ci_level=preset.causal_ci_level,
            eval_episodes=episodes,
            exploration_noise=td3_noise,
            policy_task_options=options,
            obs_stats=None if obs_stats is None else Path(obs_stats).name,
        )
        with (
            RunWriter.create(
                run_dir,
                task_id=task_id,
                algo=f"sb3-{algo}",
                config=config.to_dict(),
                seed=seed,
                action_names=list(spec.action_names),
                observation_names=list(task.observation_names),
                reward_terms=None if declared is None else declared.to_record(),
            ) as writer,
            torch_threads(1),
        ):
            for index, checkpoint in enumerate(checkpoints):
                if progress is not None:
                    progress(index, len(checkpoints), checkpoint.step)
                tensors = {k: v.float().contiguous() for k, v in checkpoint.policy_tensors.items()}
                policy_config = dict(checkpoint.policy_config)
                if normalizer is not None:
                    tensors["obs_mean"] = torch.as_tensor(normalizer["mean"], dtype=torch.float32)
                    tensors["obs_scale"] = torch.as_tensor(normalizer["scale"], dtype=torch.float32)
                    policy_config["obs_clip"] = normalizer["clip"]
                policy = Policy.from_state_dict(tensors, policy_config)
                record_policy(
                    writer, policy, checkpoint.step, task=task, eval_task=eval_task,
                    settings=preset, samples=samples, episodes=episodes, seed=seed,
                    exploration_noise=td3_noise, terms=declared,
                )  # fmt: skip
    finally:
        task.close()
        eval_task.close()
    return Path(run_dir)
