"""Preallocated tensor replay buffer: D of Algorithm 1; `newest(n)` is the local buffer D_c."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch


class Batch(NamedTuple):
    """A sampled mini-batch; `terminated` is 1.0 where the episode reached a true terminal state."""

    obs: torch.Tensor
    actions: torch.Tensor
    rewards: torch.Tensor
    next_obs: torch.Tensor
    terminated: torch.Tensor


class ReplayBuffer:
    """Ring buffer of transitions in preallocated tensors on `device`.

    Truncation: pass `terminated` only (not `terminated or truncated`) and the real last
    observation as `next_obs`, so a time-limit cut still bootstraps from Q(s', a').
    """

    _FIELDS = ("obs", "actions", "rewards", "next_obs", "terminated")

    def __init__(
        self, capacity: int, obs_dim: int, act_dim: int, device: torch.device | str = "cpu"
    ) -> None:
        self.capacity, self.obs_dim, self.act_dim = int(capacity), int(obs_dim), int(act_dim)
        self.device = torch.device(device)
        shapes = {
            "obs": (self.capacity, self.obs_dim),
            "actions": (self.capacity, self.act_dim),
            "rewards": (self.capacity,),
            "next_obs": (self.capacity, self.obs_dim),
            "terminated": (self.capacity,),
        }
        self._storage = {
            name: torch.zeros(shape, dtype=torch.float32, device=self.device)
            for name, shape in shapes.items()
        }
        # On CPU, add() writes through numpy views of the same memory: no tensor per step.
        self._numpy_views = (
            {name: t.numpy() for name, t in self._storage.items()}
            if self.device.type == "cpu"
            else None
        )
        self._batch: Batch | None = None
        self.position = 0  # next row to write
        self.size = 0

    def __len__(self) -> int:
        return self.size

    def add(
        self,
        obs: np.ndarray,
        action: np.ndarray,
        reward: float,
        next_obs: np.ndarray,
        terminated: bool,
    ) -> None:
        """Store one transition, overwriting the oldest when full."""
        row = self.position
        values = (obs, action, float(reward), next_obs, float(terminated))
        if self._numpy_views is not None:
            for name, value in zip(self._FIELDS, values, strict=True):
                self._numpy_views[name][row] = value
        else:
            for name, value in zip(self._FIELDS, values, strict=True):
                self._storage[name][row].copy_(torch.as_tensor(value), non_blocking=True)
        self.position = (row + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, batch_size: int, generator: torch.Generator | None = None) -> Batch:
        """A uniform mini-batch (with replacement) as tensors on `device`.

        `generator` lives on the buffer's device. The tensors are reused by the next `sample`
        call of the same batch size: consume (update) before sampling again.
        """
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        index = torch.randint(0, self.size, (batch_size,), generator=generator, device=self.device)
        if self._batch is None or self._batch.obs.shape[0] != batch_size:
            self._batch = Batch(
                *(
                    torch.empty((batch_size, *t.shape[1:]), dtype=t.dtype, device=self.device)
                    for t in self._storage.values()
                )
            )
        for name, out in zip(self._FIELDS, self._batch, strict=True):
            torch.index_select(self._storage[name], 0, index, out=out)
        return self._batch

    def _chronological_rows(self, n: int) -> np.ndarray:
        n = min(int(n), self.size)
        return (self.position - n + np.arange(n)) % self.capacity

    def newest(self, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(obs, actions, rewards) of the n newest transitions, oldest first (fewer if not yet
        stored), as float64 numpy copies: the causal step's local buffer D_c."""
        rows = torch.as_tensor(self._chronological_rows(n), device=self.device)
        return tuple(
            self._storage[name].index_select(0, rows).cpu().numpy().astype(np.float64)
            for name in ("obs", "actions", "rewards")
        )

    def state_dict(self) -> dict[str, torch.Tensor]:
        """Filled rows (in storage order) plus position and size, for a safetensors checkpoint."""
        state = {name: t[: self.size].clone() for name, t in self._storage.items()}
        state["position"] = torch.tensor(self.position, dtype=torch.int64)
        state["size"] = torch.tensor(self.size, dtype=torch.int64)
        return state

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        size, position = int(state["size"]), int(state["position"])
        if size > self.capacity:
            raise ValueError(f"checkpoint holds {size} transitions, capacity is {self.capacity}")
        if size < self.capacity and position != size:
            # A full ring saved from a smaller buffer: its rows would come out of order here.
            raise ValueError("replay checkpoint was written by a buffer of another capacity")
        for name, t in self._storage.items():
            if tuple(state[name].shape) != (size, *t.shape[1:]):
                raise ValueError(f"replay field {name!r} has shape {tuple(state[name].shape)}")
            t[:size].copy_(state[name])
        self.size, self.position = size, position
