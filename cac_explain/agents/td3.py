"""TD3 (Fujimoto et al. 2018): deterministic actor, twin critics, target policy smoothing, delayed
actor and target updates. The second baseline of the paper; it has no entropy, hence no weights."""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import torch

from cac_explain.agents.base import (
    make_adam,
    make_generator,
    native_bf16,
    polyak_update_,
    resolve_device,
    scalars,
)
from cac_explain.agents.config import TD3Config
from cac_explain.agents.networks import Policy, TwinCritic
from cac_explain.agents.replay import Batch
from cac_explain.agents.state import AgentState, pack_agent_state, unpack_agent_state

_TD3_MODULES = ("actor", "actor_target", "critic", "critic_target")


class TD3:
    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        config: TD3Config | None = None,
        *,
        device: torch.device | str = "cpu",
        seed: int = 0,
        algo: str = "td3",
    ) -> None:
        self.algo = algo  # the registered name (agents/algorithms.py)
        self.config = cfg = config or TD3Config()
        self.obs_dim, self.act_dim = int(obs_dim), int(act_dim)
        self.device = resolve_device(device)
        init_generator = torch.Generator().manual_seed(int(seed))
        self.generator = make_generator(seed, self.device)  # exploration and smoothing noise
        bf16 = cfg.bf16 and native_bf16(self.device)

        self.actor = Policy(
            self.obs_dim,
            self.act_dim,
            cfg.hidden_sizes,
            distribution="deterministic",
            algo=self.algo,
            generator=init_generator,
            bf16=bf16,
        ).to(self.device)
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic = TwinCritic(
            self.obs_dim,
            self.act_dim,
            cfg.hidden_sizes,
            generator=init_generator,
            head_fp32=cfg.critic_head_fp32,
            bf16=bf16,
        ).to(self.device)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.actor_optimizer = make_adam(self.actor.parameters(), cfg.actor_lr, self.device)
        self.critic_optimizer = make_adam(self.critic.parameters(), cfg.critic_lr, self.device)
        self._online_params = [*self.actor.parameters(), *self.critic.parameters()]
        self._target_params = [*self.actor_target.parameters(), *self.critic_target.parameters()]
        self._last_actor_loss = torch.tensor(float("nan"), device=self.device)
        self.num_updates = 0

    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        """Action(s) in [-1, 1]; unless `deterministic`, plus N(0, exploration_noise^2), clipped."""
        obs_t = torch.as_tensor(obs, dtype=torch.float32, device=self.device)
        single = obs_t.dim() == 1
        action = self.actor.act_tensor(obs_t.unsqueeze(0) if single else obs_t)
        if not deterministic:
            noise = torch.randn(action.shape, generator=self.generator, device=self.device)
            action = (action + self.config.exploration_noise * noise).clamp(-1.0, 1.0)
        action = action.cpu().numpy()
        return action[0] if single else action

    @property
    def bf16(self) -> bool:
        """Whether the networks' matmuls run under bf16 autocast (see `CausalSAC.bf16`)."""
        return self.critic.bf16

    @bf16.setter
    def bf16(self, enabled: bool) -> None:
        for network in (self.actor, self.actor_target, self.critic, self.critic_target):
            network.bf16 = enabled

    def update(self, batch: Batch) -> dict[str, float]:
        """A critic step; every `policy_delay` updates also an actor step and a Polyak step of
        both targets. `actor_loss` is that of the latest actor step (NaN before the first)."""
        cfg = self.config
        with torch.no_grad():
            next_action = self.smoothed_target_action(batch.next_obs)
            next_q = self.critic_target(batch.next_obs, next_action).amin(0)
            target_q = batch.rewards + cfg.gamma * (1.0 - batch.terminated) * next_q
        q = self.critic(batch.obs, batch.actions)
        critic_loss = (q - target_q).square().mean(1).sum()
        self.critic_optimizer.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_optimizer.step()

        self.num_updates += 1
        if self.num_updates % cfg.policy_delay == 0:
            action, _ = self.actor(batch.obs)
            # Q_1 only, as in the TD3 paper; critic weights detached (gradient to the action).
            actor_loss = -self.critic(batch.obs, action, detach_params=True)[0].mean()
            self.actor_optimizer.zero_grad(set_to_none=True)
            actor_loss.backward()
            self.actor_optimizer.step()
            polyak_update_(self._target_params, self._online_params, cfg.tau)
            self._last_actor_loss = actor_loss.detach()

        return scalars(
            critic_loss=critic_loss,
            actor_loss=self._last_actor_loss,
            q_mean=q.mean(),
            target_q_mean=target_q.mean(),
        )

    @torch.no_grad()
    def smoothed_target_action(self, next_obs: torch.Tensor) -> torch.Tensor:
        """Target policy smoothing: mu'(s') + clip(N(0, policy_noise^2), +-noise_clip), clipped
        to [-1, 1]."""
        cfg = self.config
        target_action, _ = self.actor_target(next_obs)
        noise = torch.randn(target_action.shape, generator=self.generator, device=self.device)
        noise = (noise * cfg.policy_noise).clamp(-cfg.noise_clip, cfg.noise_clip)
        return (target_action + noise).clamp(-1.0, 1.0)

    # ----------------------------------------------------------------------------- checkpoints
    def policy_state_dict(self) -> dict[str, torch.Tensor]:
        return {k: v.detach().cpu().clone() for k, v in self.actor.state_dict().items()}

    def policy_config(self) -> dict[str, Any]:
        return self.actor.config()

    def state_dict(self) -> AgentState:
        extra = {"last_actor_loss": self._last_actor_loss.clone().reshape(1)}
        return pack_agent_state(self, _TD3_MODULES, self._optimizers(), extra)

    def load_state_dict(self, state: AgentState) -> None:
        tensors = unpack_agent_state(self, state, _TD3_MODULES, self._optimizers())
        self._last_actor_loss = tensors["last_actor_loss"].reshape(()).to(self.device)

    def _optimizers(self) -> dict[str, torch.optim.Optimizer]:
        return {"critic_optimizer": self.critic_optimizer, "actor_optimizer": self.actor_optimizer}
