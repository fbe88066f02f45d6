"""The reward terms of the newest transitions, beside the replay buffer's rows.

The causal step fits each reward term of the local buffer D_c (the N_c newest transitions)
against the same states and actions as the total reward, so the trainer keeps each step's terms
(`envs.RewardTerms.values`) in a ring of the last N_c steps: D_c's terms, and nothing the
updates need, so the replay buffer stays as it is.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch


class RewardTermLog:
    """A ring of the reward terms of the last `capacity` env steps, one column per term."""

    def __init__(self, names: Sequence[str], capacity: int) -> None:
        self.names = tuple(names)
        self.capacity = int(capacity)
        self._values = np.full((self.capacity, len(self.names)), np.nan)
        self.position = 0  # next row to write
        self.size = 0

    def add(self, values: Sequence[float]) -> None:
        self._values[self.position] = values
        self.position = (self.position + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def newest(self, n: int) -> np.ndarray:
        """The terms of the n newest steps, oldest first, shape (n, terms); rows the log did not
        see (steps before a resume from a state that kept no terms) are NaN."""
        n = int(n)
        if n > self.capacity:
            raise ValueError(f"the log keeps {self.capacity} steps, {n} were asked for")
        seen = min(n, self.size)
        rows = (self.position - seen + np.arange(seen)) % self.capacity
        missing = np.full((n - seen, len(self.names)), np.nan)
        return np.concatenate([missing, self._values[rows]])

    def by_name(self, n: int) -> dict[str, np.ndarray]:
        """`newest(n)` as one array per term."""
        newest = self.newest(n)
        return {name: newest[:, i] for i, name in enumerate(self.names)}

    def state_dict(self) -> dict[str, torch.Tensor]:
        return {
            "values": torch.from_numpy(self._values.copy()),
            "position": torch.tensor(self.position, dtype=torch.int64),
            "size": torch.tensor(self.size, dtype=torch.int64),
        }

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        values = state["values"].numpy()
        if values.shape != self._values.shape:
            raise ValueError(
                f"the resume state's reward terms have shape {values.shape}, this run's log "
                f"{self._values.shape}: the run's terms or N_c changed"
            )
        self._values[:] = values
        self.position, self.size = int(state["position"]), int(state["size"])
