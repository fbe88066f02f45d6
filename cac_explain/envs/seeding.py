"""Which seed resets which episode of a run, shared by the trainer and every replay of it."""

from __future__ import annotations

_SEED_STRIDE = 1_000_003
_EVAL_SEED_OFFSET = 2**30


def episode_seed(run_seed: int, episode: int, evaluation: bool = False) -> int:
    """Seed of a training or evaluation episode: distinct, reproducible, below 2**31."""
    return (run_seed * _SEED_STRIDE + (_EVAL_SEED_OFFSET if evaluation else 0) + episode) % 2**31
