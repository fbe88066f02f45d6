"""Training hooks: code that runs as training goes, without touching the loop.

Stable-Baselines3's `BaseCallback` is the model: subclass `TrainingHook`, override the events you
need, and pass instances to `Trainer(..., hooks=[...])` (or `Trainer.resume`). Each event gets
the trainer (its `config`, `step`, `run_dir`, `last_eval`, `current_weights`) and the record the
trainer has just written to the run, so a hook sees exactly what the run stores. The command
line's progress bar is one hook.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from cac_explain.training.trainer import Trainer


@dataclass
class Progress:
    """What a progress display shows after each train record."""

    step: int
    total_steps: int
    steps_per_s: float
    success_rate: float | None
    mean_return: float | None
    weights: dict[str, float] | None


class TrainingHook:
    """Does nothing at every event; override the ones you need."""

    def on_training_start(self, trainer: Trainer) -> None:
        """Before the first step of this session (also of a resumed run)."""

    def on_train_record(self, trainer: Trainer, record: dict[str, Any], progress: Progress) -> None:
        """After each `train.jsonl` record (every `train_log_every` steps)."""

    def on_causal_step(self, trainer: Trainer, record: dict[str, Any]) -> None:
        """After each causal step's `timeline.jsonl` record."""

    def on_evaluation(self, trainer: Trainer, record: dict[str, Any]) -> None:
        """After each evaluation's `eval.jsonl` record."""

    def on_checkpoint(self, trainer: Trainer, step: int) -> None:
        """After the policy checkpoint and resume state of `step` are saved."""

    def on_training_end(self, trainer: Trainer) -> None:
        """When the session ends: finished, stopped, interrupted or failed (the run's files are
        closed by then)."""
