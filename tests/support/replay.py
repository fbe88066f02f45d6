"""Replay buffers of random transitions, and batches drawn from them, for agent tests."""

from __future__ import annotations

import numpy as np
import torch

from cac_explain.agents import Batch, ReplayBuffer


def random_replay(
    obs_dim: int, act_dim: int, n: int = 200, seed: int = 0, terminal_share: float = 0.2
) -> ReplayBuffer:
    rng = np.random.default_rng(seed)
    replay = ReplayBuffer(n, obs_dim, act_dim)
    for _ in range(n):
        replay.add(
            rng.standard_normal(obs_dim),
            rng.uniform(-1, 1, act_dim),
            rng.standard_normal(),
            rng.standard_normal(obs_dim),
            rng.random() < terminal_share,
        )
    return replay


def fixed_batch(obs_dim: int, act_dim: int, batch_size: int = 32, seed: int = 0, **kwargs) -> Batch:
    """A batch of its own tensors (the buffer reuses its sample tensors on the next call)."""
    batch = random_replay(obs_dim, act_dim, seed=seed, **kwargs).sample(
        batch_size, torch.Generator().manual_seed(seed)
    )
    return type(batch)(*(t.clone() for t in batch))
