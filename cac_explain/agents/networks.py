"""Networks: the policy (standalone, enough to roll out a checkpoint) and the twin critics.

Both critics live in one `TwinCritic` whose weights are shaped (2, in, out): one batched matmul
(`torch.baddbmm`) runs both, which halves the number of kernel launches and gives the matmul unit
bigger blocks of work; this is one of the reasons our update is several times faster than two
separate `nn.Sequential` critics on this CPU.
"""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np
import torch
from torch import nn

LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)
LOG_2 = math.log(2.0)

DISTRIBUTIONS = ("tanh_gaussian", "deterministic", "clipped_gaussian")


def tanh_gaussian_log_prob_per_dim(
    pre_tanh: torch.Tensor, noise: torch.Tensor, log_std: torch.Tensor
) -> torch.Tensor:
    """log pi(a_i | s) for each action dimension i of a = tanh(u), u = mean + std * noise.

    Per dimension, not summed: CAC weights each term before the sum (Eq. 2.1). (u - mean) / std is
    `noise` exactly, so the Gaussian term needs no division. log(1 - tanh(u)^2) is computed as
    2 (log 2 - u - softplus(-2u)), which stays finite where tanh(u) rounds to +-1.
    """
    gaussian = -0.5 * noise.square() - log_std - LOG_SQRT_2PI
    tanh_correction = 2.0 * (LOG_2 - pre_tanh - nn.functional.softplus(-2.0 * pre_tanh))
    return gaussian - tanh_correction


def sample_tanh_gaussian(
    mean: torch.Tensor, log_std: torch.Tensor, noise: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Reparameterised a = tanh(mean + std * noise) and its per-dimension log-probabilities."""
    pre_tanh = mean + log_std.exp() * noise
    return torch.tanh(pre_tanh), tanh_gaussian_log_prob_per_dim(pre_tanh, noise, log_std)


def _init_linear_(
    weight: torch.Tensor, bias: torch.Tensor, fan_in: int, fan_out: int, init: str, generator
) -> None:
    """Draw from our generator, so an agent is seeded alone. "xavier_uniform": Xavier-uniform
    weights, zero biases (ACE model.py `weights_init_`); "torch_default": nn.Linear's own."""
    if init == "xavier_uniform":
        bound = math.sqrt(6.0 / (fan_in + fan_out))
        weight.uniform_(-bound, bound, generator=generator)
        bias.zero_()
    elif init == "torch_default":
        bound = 1.0 / math.sqrt(fan_in)
        weight.uniform_(-bound, bound, generator=generator)
        bias.uniform_(-bound, bound, generator=generator)
    else:
        raise ValueError(f"unknown weight init {init!r}")


# Training uses ReLU and ELU (`agents.config.ACTIVATIONS`); Tanh is for imported policies (PPO's).
_ACTIVATION_MODULES: dict[str, Any] = {
    "relu": lambda: nn.ReLU(inplace=True),
    "elu": lambda: nn.ELU(inplace=True),
    "tanh": nn.Tanh,
}


def _activation(name: str) -> nn.Module:
    if name not in _ACTIVATION_MODULES:
        raise ValueError(
            f"unsupported activation {name!r}; choose from {tuple(_ACTIVATION_MODULES)}"
        )
    return _ACTIVATION_MODULES[name]()


def layer_activations(n_layers: int, first: str, rest: str) -> tuple[str, ...]:
    """The activation after each of `n_layers` hidden layers."""
    return tuple(first if i == 0 else rest for i in range(n_layers))


class Policy(nn.Module):
    """The actor: an MLP from observation to action in [-1, 1].

    `distribution="tanh_gaussian"` (SAC, CAC): the head gives mean and log std of a Gaussian that
    tanh squashes; `"deterministic"` (TD3): the head gives the action through tanh;
    `"clipped_gaussian"` (imported PPO policies): the head gives the mean of a Gaussian with a
    state-independent log std (the `log_std` parameter), its actions clipped to [-1, 1].
    `log_std_bounds="clamp"` clamps the head's log std into [log_std_min, log_std_max] (ACE
    model.py `GaussianCausalPolicy.forward`); `"tanh"` squashes it into them (pytorch_sac).
    With `bf16`, `forward` runs the matmuls under bf16 autocast and returns fp32; acting is
    always fp32. This class is all a renderer needs to act from a checkpoint (`from_state_dict`).
    """

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        hidden_sizes: tuple[int, ...],
        distribution: str = "tanh_gaussian",
        log_std_min: float = -5.0,
        log_std_max: float = 2.0,
        algo: str = "sac",
        generator: torch.Generator | None = None,
        *,
        activations: tuple[str, ...] | None = None,
        log_std_bounds: str = "tanh",
        weight_init: str = "torch_default",
        bf16: bool = False,
        obs_clip: float | None = None,
    ) -> None:
        super().__init__()
        if distribution not in DISTRIBUTIONS:
            raise ValueError(f"distribution must be one of {DISTRIBUTIONS}, got {distribution!r}")
        if log_std_bounds not in ("clamp", "tanh"):
            raise ValueError(f"log_std_bounds must be clamp or tanh, got {log_std_bounds!r}")
        self.obs_dim, self.act_dim = int(obs_dim), int(act_dim)
        self.hidden_sizes = tuple(int(h) for h in hidden_sizes)
        self.activations = tuple(activations or ("relu",) * len(self.hidden_sizes))
        if len(self.activations) != len(self.hidden_sizes):
            raise ValueError("one activation per hidden layer")
        self.distribution = distribution
        self.log_std_min, self.log_std_max = float(log_std_min), float(log_std_max)
        self.log_std_bounds = log_std_bounds
        self.algo = algo
        self.bf16 = bf16
        widths = (self.obs_dim, *self.hidden_sizes)
        layers: list[nn.Module] = []
        for (fan_in, fan_out), name in zip(
            itertools.pairwise(widths), self.activations, strict=True
        ):
            layers += [nn.Linear(fan_in, fan_out), _activation(name)]
        self.trunk = nn.Sequential(*layers)
        head_out = 2 * self.act_dim if distribution == "tanh_gaussian" else self.act_dim
        self.head = nn.Linear(widths[-1], head_out)
        if distribution == "clipped_gaussian":
            self.log_std = nn.Parameter(torch.zeros(self.act_dim))
        # Observations normalised before the trunk, as an imported agent trained under SB3's
        # VecNormalize saw them: ((obs - obs_mean) * obs_scale) clipped to +-obs_clip.
        self.obs_clip = None if obs_clip is None else float(obs_clip)
        if self.obs_clip is not None:
            self.register_buffer("obs_mean", torch.zeros(self.obs_dim))
            self.register_buffer("obs_scale", torch.ones(self.obs_dim))
        with torch.no_grad():
            for module in self.trunk:
                if isinstance(module, nn.Linear):
                    _init_linear_(
                        module.weight, module.bias, module.in_features, module.out_features,
                        weight_init, generator,
                    )  # fmt: skip
            # ACE's head is two layers of act_dim outputs (mean_linear, log_std_linear), so each
            # half gets the Xavier bound of its own fan_out.
            halves = 2 if distribution == "tanh_gaussian" and weight_init == "xavier_uniform" else 1
            rows = head_out // halves
            for weight, bias in zip(
                self.head.weight.split(rows), self.head.bias.split(rows), strict=True
            ):
                _init_linear_(weight, bias, widths[-1], rows, weight_init, generator)

    def config(self) -> dict[str, Any]:
        """JSON-able description; with `state_dict()` it rebuilds the policy."""
        return {
            "algo": self.algo,
            "obs_dim": self.obs_dim,
            "act_dim": self.act_dim,
            "hidden_sizes": list(self.hidden_sizes),
            "activations": list(self.activations),
            "distribution": self.distribution,
            "log_std_min": self.log_std_min,
            "log_std_max": self.log_std_max,
            "log_std_bounds": self.log_std_bounds,
            **({} if self.obs_clip is None else {"obs_clip": self.obs_clip}),
        }

    @classmethod
    def from_state_dict(
        cls,
        tensors: dict[str, torch.Tensor],
        config: dict[str, Any],
        device: torch.device | str = "cpu",
    ) -> Policy:
        """A policy from `Agent.policy_state_dict()` and `Agent.policy_config()`, in eval mode.
        Checkpoints written before the ACE backbone (one "activation", no "log_std_bounds") are
        ReLU networks whose log std tanh squashes: they load as such."""
        hidden_sizes = tuple(config["hidden_sizes"])
        activations = config.get("activations") or [config.get("activation", "relu")] * len(
            hidden_sizes
        )
        policy = cls(
            obs_dim=config["obs_dim"],
            act_dim=config["act_dim"],
            hidden_sizes=hidden_sizes,
            distribution=config["distribution"],
            log_std_min=config.get("log_std_min", -5.0),
            log_std_max=config.get("log_std_max", 2.0),
            algo=config.get("algo", "sac"),
            activations=tuple(activations),
            log_std_bounds=config.get("log_std_bounds", "tanh"),
            obs_clip=config.get("obs_clip"),
        )
        policy.load_state_dict(tensors)
        return policy.to(device).eval()

    def forward(
        self, obs: torch.Tensor, *, bf16: bool | None = None
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """(mean, log_std) of the pre-tanh Gaussian; (tanh action, None) when deterministic.
        `bf16` overrides the policy's own setting for this call."""
        if self.obs_clip is not None:
            obs = ((obs - self.obs_mean) * self.obs_scale).clamp(-self.obs_clip, self.obs_clip)
        with torch.autocast(
            obs.device.type, dtype=torch.bfloat16, enabled=self.bf16 if bf16 is None else bf16
        ):
            out = self.head(self.trunk(obs))
        # fp32 from here on: log-probabilities need the precision.
        out = out.float()
        if self.distribution == "deterministic":
            return torch.tanh(out), None
        if self.distribution == "clipped_gaussian":
            return out, self.log_std.expand_as(out)
        mean, raw_log_std = out.chunk(2, dim=-1)
        if self.log_std_bounds == "clamp":
            return mean, raw_log_std.clamp(self.log_std_min, self.log_std_max)
        log_std = self.log_std_min + 0.5 * (self.log_std_max - self.log_std_min) * (
            torch.tanh(raw_log_std) + 1.0
        )
        return mean, log_std

    @torch.no_grad()
    def act_tensor(
        self,
        obs: torch.Tensor,
        deterministic: bool = True,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        """Actions for a batch of observations (fp32, no autocast: acting is not the hot path)."""
        mean, log_std = self(obs, bf16=False)
        if self.distribution == "deterministic":
            if not deterministic:
                raise ValueError("a deterministic policy samples no actions; the agent adds noise")
            return mean
        squash = self.squash
        if deterministic:
            return squash(mean)
        noise = torch.randn(mean.shape, generator=generator, device=mean.device, dtype=mean.dtype)
        return squash(mean + log_std.exp() * noise)

    def squash(self, pre_action: torch.Tensor) -> torch.Tensor:
        """A Gaussian draw (or its mean) as an action in [-1, 1]: tanh for the squashed
        Gaussian, clipping for the clipped one."""
        if self.distribution == "clipped_gaussian":
            return pre_action.clamp(-1.0, 1.0)
        return torch.tanh(pre_action)

    def act(
        self,
        obs: np.ndarray,
        deterministic: bool = True,
        generator: torch.Generator | None = None,
    ) -> np.ndarray:
        """Action(s) in [-1, 1] for obs of shape (obs_dim,) or (B, obs_dim)."""
        device = self.head.weight.device
        obs_t = torch.as_tensor(obs, dtype=torch.float32, device=device)
        single = obs_t.dim() == 1
        actions = self.act_tensor(obs_t.unsqueeze(0) if single else obs_t, deterministic, generator)
        actions = actions.cpu().numpy()
        return actions[0] if single else actions


class TwinCritic(nn.Module):
    """Two Q(s, a) MLPs evaluated together: forward gives Q values shaped (2, B).

    With `bf16`, the hidden layers' matmuls run under bf16 autocast. With `head_fp32`, the output
    layer runs in fp32 even then: bf16 keeps 8 significant bits, so Q values near 100 come out
    0.5 apart, as coarse as the differences Q(s, a') - Q(s, a) the actor climbs and the TD errors
    the critic learns from.
    """

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        hidden_sizes: tuple[int, ...],
        generator: torch.Generator | None = None,
        n_critics: int = 2,
        *,
        activations: tuple[str, ...] | None = None,
        weight_init: str = "torch_default",
        head_fp32: bool = False,
        bf16: bool = False,
    ) -> None:
        super().__init__()
        widths = (obs_dim + act_dim, *hidden_sizes, 1)
        self.activations = tuple(activations or ("relu",) * len(hidden_sizes))
        if len(self.activations) != len(hidden_sizes):
            raise ValueError("one activation per hidden layer")
        for name in self.activations:
            _activation(name)  # validates
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for fan_in, fan_out in itertools.pairwise(widths):
            weight = torch.empty(n_critics, fan_in, fan_out)
            bias = torch.empty(n_critics, 1, fan_out)
            _init_linear_(weight, bias, fan_in, fan_out, weight_init, generator)
            self.weights.append(nn.Parameter(weight))
            self.biases.append(nn.Parameter(bias))
        self.n_critics = n_critics
        self.head_fp32 = head_fp32
        self.bf16 = bf16

    def forward(
        self, obs: torch.Tensor, action: torch.Tensor, detach_params: bool = False
    ) -> torch.Tensor:
        """Q values (n_critics, B). `detach_params`: gradients reach the action but no critic
        weight, which saves the weight-gradient matmuls in the actor's backward pass."""
        x = torch.cat([obs, action], dim=-1).expand(self.n_critics, -1, -1)
        params = list(zip(self.weights, self.biases, strict=True))
        if detach_params:
            params = [(weight.detach(), bias.detach()) for weight, bias in params]
        weight, bias = params[-1]
        with torch.autocast(x.device.type, dtype=torch.bfloat16, enabled=self.bf16):
            for (hidden_weight, hidden_bias), name in zip(
                params[:-1], self.activations, strict=True
            ):
                x = torch.baddbmm(hidden_bias, x, hidden_weight)
                # in place: one activation buffer less per layer
                x = torch.relu_(x) if name == "relu" else nn.functional.elu_(x)
            if not self.head_fp32:
                x = torch.baddbmm(bias, x, weight)
        if self.head_fp32:
            with torch.autocast(x.device.type, enabled=False):  # also under a caller's autocast
                x = torch.baddbmm(bias.float(), x.float(), weight.float())
        return x.squeeze(-1).float()
