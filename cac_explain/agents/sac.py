"""CAC: SAC with the causal policy-reward entropy (paper Eq. 2.1, E.1). SAC is w = ones.

    H_c(pi(.|s)) = -E_a[ sum_i w_i log pi(a_i|s) ],   w = B_{a->r|s} (mean 1)

The per-dimension log-probabilities of the tanh-squashed Gaussian (tanh correction included) are
multiplied by w before the sum, in all three places the entropy appears:
  (c) the soft Bellman target   y = r + gamma (1 - d) (min_j Q'_j(s', a')
                                                    - alpha sum_i w_i log pi(a'_i|s'))
  (a) the actor loss            E[ alpha sum_i w_i log pi(a_i|s) - min_j Q_j(s, a) ]
  (b) the temperature loss      E[ log alpha (-sum_i w_i log pi(a_i|s) - target_entropy) ]
Order per update k = 0, 1, 2, ... as in ACE's model/algorithm.py (`ACE_agent.update_parameters`):
the critics; then, when k % policy_update_interval == 0, the actor and the temperature; then, when
k % target_update_interval == 0, a Polyak step of the target critics. ACE updates the actor, the
temperature and the targets together every 2nd update; pytorch_sac (`pytorch-sac` presets)
updates the actor and the temperature at every update.
"""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np
import torch

from cac_explain.agents import dormancy
from cac_explain.agents.base import (
    make_adam,
    make_generator,
    native_bf16,
    polyak_update_,
    resolve_device,
    scalars,
)
from cac_explain.agents.config import SACConfig
from cac_explain.agents.networks import (
    Policy,
    TwinCritic,
    layer_activations,
    sample_tanh_gaussian,
)
from cac_explain.agents.replay import Batch
from cac_explain.agents.state import AgentState, pack_agent_state, unpack_agent_state


def causal_log_prob(log_prob_per_dim: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """sum_i w_i log pi(a_i|s): the weighted log-probability whose negative mean is H_c."""
    return (log_prob_per_dim * weights).sum(-1)


_SAC_MODULES = ("actor", "critic", "critic_target")


class CausalSAC:
    """SAC with causal action weights. `causal=False` is plain SAC: the weights stay ones."""

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        config: SACConfig | None = None,
        *,
        causal: bool = True,
        device: torch.device | str = "cpu",
        seed: int = 0,
        algo: str | None = None,
    ) -> None:
        self.config = cfg = config or SACConfig()
        self.obs_dim, self.act_dim = int(obs_dim), int(act_dim)
        self.causal = causal
        # The registered name (agents/algorithms.py), which resume states are checked against.
        self.algo = algo or ("cac" if causal else "sac")
        self.device = resolve_device(device)
        # Initial weights come from a CPU generator: the same seed gives the same network anywhere.
        init_generator = torch.Generator().manual_seed(int(seed))
        self.generator = make_generator(seed, self.device)  # action sampling and update noise
        activations = layer_activations(len(cfg.hidden_sizes), cfg.first_activation, cfg.activation)
        bf16 = cfg.bf16 and native_bf16(self.device)

        self.actor = Policy(
            self.obs_dim,
            self.act_dim,
            cfg.hidden_sizes,
            distribution="tanh_gaussian",
            log_std_min=cfg.log_std_min,
            log_std_max=cfg.log_std_max,
            algo=self.algo,
            generator=init_generator,
            activations=activations,
            log_std_bounds=cfg.log_std_bounds,
            weight_init=cfg.weight_init,
            bf16=bf16,
        ).to(self.device)
        self.critic = TwinCritic(
            self.obs_dim,
            self.act_dim,
            cfg.hidden_sizes,
            generator=init_generator,
            activations=activations,
            weight_init=cfg.weight_init,
            head_fp32=cfg.critic_head_fp32,
            bf16=bf16,
        ).to(self.device)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.log_alpha = torch.tensor(
            math.log(cfg.initial_alpha), device=self.device, requires_grad=cfg.autotune_alpha
        )
        self.target_entropy = (
            float(cfg.target_entropy) if cfg.target_entropy is not None else -float(self.act_dim)
        )
        self.causal_weights = torch.ones(self.act_dim, device=self.device)

        self.critic_optimizer = make_adam(self.critic.parameters(), cfg.critic_lr, self.device)
        self.actor_optimizer = make_adam(self.actor.parameters(), cfg.actor_lr, self.device)
        self.alpha_optimizer = (
            make_adam([self.log_alpha], cfg.alpha_lr, self.device) if cfg.autotune_alpha else None
        )
        self._critic_params = list(self.critic.parameters())
        self._critic_target_params = list(self.critic_target.parameters())
        self._noise: torch.Tensor | None = None
        self.num_updates = 0
        # What `update` calls for its losses: these methods, or their compiled versions.
        self._critic_losses = self.critic_losses
        self._policy_losses = self.policy_losses
        if cfg.compile_losses:
            self.compile()
        nan = torch.full((), float("nan"), device=self.device)
        # Diagnostics of the newest actor step (NaN before the first), reported at every update.
        self._policy_diagnostics: dict[str, torch.Tensor] = {
            "actor_loss": nan,
            "alpha_loss": nan,
            "entropy": nan,
            "weighted_entropy": nan,
            "entropy_per_dim": torch.full((self.act_dim,), float("nan"), device=self.device),
            "log_std_per_dim": torch.full((self.act_dim,), float("nan"), device=self.device),
        }
        # The newest dormancy reset's measure and factor (NaN before the first), in every
        # update's scalars while the reset is on.
        self._dormancy_diagnostics: dict[str, float] = {
            "dormant_share_actor": math.nan,
            "dormant_share_critic": math.nan,
            "dormancy_factor": math.nan,
            "dormancy_resets": 0,
        }

    # ----------------------------------------------------------------------------- interface
    def set_causal_weights(self, weights: np.ndarray) -> None:
        """Use `weights` (shape (act_dim,), non-negative, mean 1) from the next update on."""
        if not self.causal:
            raise ValueError("plain SAC keeps uniform weights; build CausalSAC(causal=True)")
        w = np.asarray(weights, dtype=np.float64)
        if w.shape != (self.act_dim,):
            raise ValueError(f"causal weights must have shape ({self.act_dim},), got {w.shape}")
        if not np.all(np.isfinite(w)) or np.any(w < 0):
            raise ValueError(f"causal weights must be finite and non-negative, got {w}")
        # Mean 1 keeps H_c on the scale of the usual entropy, so target_entropy = -dim_A still fits.
        if not math.isclose(float(w.mean()), 1.0, abs_tol=1e-3):
            raise ValueError(f"causal weights must average 1, got mean {w.mean():.6f}")
        self.causal_weights.copy_(torch.as_tensor(w, dtype=torch.float32))

    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        """Action(s) in [-1, 1] for obs (obs_dim,) or (B, obs_dim); samples from the agent's
        generator unless `deterministic` (then tanh(mean))."""
        return self.actor.act(obs, deterministic=deterministic, generator=self.generator)

    def compile(self) -> None:
        """Compile the critic and policy loss computations, forward and backward, with
        torch.compile (inductor); the optimizer steps and the Polyak step stay eager."""
        self._critic_losses = torch.compile(self.critic_losses, dynamic=False)
        self._policy_losses = torch.compile(self.policy_losses, dynamic=False)

    @property
    def bf16(self) -> bool:
        """Whether the networks' matmuls run under bf16 autocast: `config.bf16` where the device
        computes bf16 natively (`native_bf16`). Settable, e.g. to test emulated bf16."""
        return self.critic.bf16

    @bf16.setter
    def bf16(self, enabled: bool) -> None:
        for network in (self.actor, self.critic, self.critic_target):
            network.bf16 = enabled

    @property
    def alpha(self) -> float:
        return float(self.log_alpha.detach().exp())

    # ----------------------------------------------------------------------------- update
    def update(self, batch: Batch) -> dict[str, Any]:
        """One gradient step of the critics and, on their schedules, of the actor, the temperature
        and the target critics. Returns floats, plus `entropy_per_dim` and `log_std_per_dim`
        (lists, one value per action dimension) of the newest actor step."""
        cfg = self.config
        update_index = self.num_updates
        noise = self._draw_noise(batch.obs.shape[0])
        alpha = self.log_alpha.detach().exp()

        # Policy evaluation with the causal soft Bellman target (Eq. E.1).
        critic_loss, q, target_q = self._critic_losses(batch, noise[0])
        self.critic_optimizer.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_optimizer.step()

        # Policy optimisation with the causal entropy (Eq. 2.1), against the updated critics.
        if update_index % cfg.policy_update_interval == 0:
            losses = self._policy_losses(batch, noise[1])
            self.actor_optimizer.zero_grad(set_to_none=True)
            if self.alpha_optimizer is not None:
                self.alpha_optimizer.zero_grad(set_to_none=True)
                # The two graphs share no parameter (each loss detaches the other's input): one
                # backward pass fills both gradients.
                (losses["actor_loss"] + losses["alpha_loss"]).backward()
                self.alpha_optimizer.step()
            else:
                losses["actor_loss"].backward()
            self.actor_optimizer.step()
            self._policy_diagnostics = {
                "actor_loss": losses["actor_loss"].detach(),
                "alpha_loss": losses["alpha_loss"].detach(),
                "entropy": -losses["log_prob_per_dim"].sum(-1).mean(),
                "weighted_entropy": -losses["causal_log_prob"].mean(),
                "entropy_per_dim": -losses["log_prob_per_dim"].mean(0),
                "log_std_per_dim": losses["log_std"].mean(0),
            }

        if update_index % cfg.target_update_interval == 0:
            polyak_update_(self._critic_target_params, self._critic_params, cfg.tau)
        # Last in the update, as in ACE's model/algorithm.py (its `updates` is our update_index).
        if (
            cfg.dormancy_reset
            and update_index % cfg.dormancy_reset_interval == 0
            and update_index > cfg.dormancy_reset_after
        ):
            self.dormancy_reset()
        self.num_updates += 1

        diagnostics = self._policy_diagnostics
        values = scalars(
            critic_loss=critic_loss,
            actor_loss=diagnostics["actor_loss"],
            alpha_loss=diagnostics["alpha_loss"],
            alpha=alpha,
            entropy=diagnostics["entropy"],
            weighted_entropy=diagnostics["weighted_entropy"],
            q_mean=q.mean(),
            target_q_mean=target_q.mean(),
        )
        per_dim = torch.stack([diagnostics["entropy_per_dim"], diagnostics["log_std_per_dim"]])
        values["entropy_per_dim"], values["log_std_per_dim"] = per_dim.tolist()
        if cfg.dormancy_reset:
            values.update(self._dormancy_diagnostics)
        return values

    def dormancy_reset(self) -> None:
        """ACE's reset (`agents/dormancy.py`): the actor's dormant share sets the factor, then
        actor, critics and target critics are each blended with a fresh init by it. Reads the
        gradients of the newest actor and critic steps, so it runs at the end of an update."""
        with torch.no_grad():
            actor, critic = dormancy.actor_layers(self.actor), dormancy.critic_layers(self.critic)
            threshold = self.config.dormancy_threshold
            actor_share = dormancy.dormant_share(actor, threshold)
            # Recorded beside the actor's (ACE measures only the actor; the critic's decides
            # nothing).
            critic_share = dormancy.dormant_share(critic, threshold)
            factor = dormancy.perturb_factor(actor_share)
            target = dormancy.critic_layers(self.critic_target)
            for layers in (actor, critic, target):
                dormancy.blend_with_fresh_init_(layers, factor, self.generator)
        dormancy.clear_optimizer_state(self.actor_optimizer)
        dormancy.clear_optimizer_state(self.critic_optimizer)
        self._dormancy_diagnostics = {
            "dormant_share_actor": actor_share,
            "dormant_share_critic": critic_share,
            "dormancy_factor": factor,
            "dormancy_resets": self._dormancy_diagnostics["dormancy_resets"] + 1,
        }

    def critic_losses(
        self, batch: Batch, noise: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(sum over both critics of the MSE to the target y, Q (2, B), y (B,))."""
        target_q = self.soft_bellman_target(batch, noise)
        q = self.critic(batch.obs, batch.actions)
        return (q - target_q).square().mean(1).sum(), q, target_q

    @torch.no_grad()
    def soft_bellman_target(self, batch: Batch, noise: torch.Tensor) -> torch.Tensor:
        """y = r + gamma (1 - terminated) (min_j Q'_j(s', a') - alpha sum_i w_i log pi(a'_i|s'))."""
        alpha = self.log_alpha.exp()
        next_mean, next_log_std = self.actor(batch.next_obs)
        next_action, next_log_prob_per_dim = sample_tanh_gaussian(next_mean, next_log_std, noise)
        next_causal_log_prob = causal_log_prob(next_log_prob_per_dim, self.causal_weights)
        next_q = self.critic_target(batch.next_obs, next_action).amin(0)
        soft_value = next_q - alpha * next_causal_log_prob
        return batch.rewards + self.config.gamma * (1.0 - batch.terminated) * soft_value

    def policy_losses(self, batch: Batch, noise: torch.Tensor) -> dict[str, torch.Tensor]:
        """Actor loss and temperature loss, both with the weighted log-probability."""
        alpha = self.log_alpha.detach().exp()
        mean, log_std = self.actor(batch.obs)
        action, log_prob_per_dim = sample_tanh_gaussian(mean, log_std, noise)
        weighted = causal_log_prob(log_prob_per_dim, self.causal_weights)
        # Critic weights detached: the actor's gradient flows through Q into the action only.
        q_pi = self.critic(batch.obs, action, detach_params=True).amin(0)
        actor_loss = (alpha * weighted - q_pi).mean()
        entropy_gap = (-weighted.detach() - self.target_entropy).mean()
        # Both push log_alpha up while H_c is below its target. "log_alpha" is ACE's
        # -(log_alpha (log pi + target)).mean() (model/algorithm.py); "alpha" scales the
        # gradient by alpha.
        if self.config.temperature_loss == "log_alpha":
            alpha_loss = self.log_alpha * entropy_gap
        else:
            alpha_loss = self.log_alpha.exp() * entropy_gap
        return {
            "actor_loss": actor_loss,
            "alpha_loss": alpha_loss,
            "alpha": alpha,
            "log_prob_per_dim": log_prob_per_dim.detach(),
            "causal_log_prob": weighted.detach(),
            "log_std": log_std.detach(),
        }

    def _draw_noise(self, batch_size: int) -> torch.Tensor:
        """Standard-normal noise (2, B, act_dim) for the target's and the actor's actions, drawn
        into one reused tensor."""
        shape = (2, batch_size, self.act_dim)
        if self._noise is None or self._noise.shape != shape:
            self._noise = torch.empty(shape, device=self.device)
        return self._noise.normal_(generator=self.generator)

    # ----------------------------------------------------------------------------- checkpoints
    def policy_state_dict(self) -> dict[str, torch.Tensor]:
        """The actor's tensors only: with `policy_config()`, enough for `Policy.from_state_dict`."""
        return {k: v.detach().cpu().clone() for k, v in self.actor.state_dict().items()}

    def policy_config(self) -> dict[str, Any]:
        return self.actor.config()

    def state_dict(self) -> AgentState:
        """Networks, targets, optimizers, temperature, weights, RNG and counters."""
        extra = {
            "log_alpha": self.log_alpha.detach().clone().reshape(1),
            "causal_weights": self.causal_weights.clone(),
            **{
                f"policy_diagnostics.{name}": value.clone().reshape(-1)
                for name, value in self._policy_diagnostics.items()
            },
        }
        if self.config.dormancy_reset:
            extra["dormancy_diagnostics"] = torch.tensor(
                list(self._dormancy_diagnostics.values()), dtype=torch.float64
            )
        return pack_agent_state(self, _SAC_MODULES, self._optimizers(), extra)

    def load_state_dict(self, state: AgentState) -> None:
        tensors = unpack_agent_state(self, state, _SAC_MODULES, self._optimizers())
        with torch.no_grad():
            self.log_alpha.copy_(tensors["log_alpha"].reshape(()))
        self.causal_weights.copy_(tensors["causal_weights"])
        # States saved before diagnostics were kept report NaN until the next actor step.
        for name, value in self._policy_diagnostics.items():
            saved = tensors.get(f"policy_diagnostics.{name}")
            if saved is not None:
                self._policy_diagnostics[name] = saved.to(self.device).reshape(value.shape)
        saved = tensors.get("dormancy_diagnostics")  # states from before the reset existed: none
        if saved is not None:
            values = saved.tolist()
            values[-1] = int(values[-1])
            self._dormancy_diagnostics = dict(zip(self._dormancy_diagnostics, values, strict=True))

    def _optimizers(self) -> dict[str, torch.optim.Optimizer]:
        optimizers = {
            "critic_optimizer": self.critic_optimizer,
            "actor_optimizer": self.actor_optimizer,
        }
        if self.alpha_optimizer is not None:
            optimizers["alpha_optimizer"] = self.alpha_optimizer
        return optimizers
