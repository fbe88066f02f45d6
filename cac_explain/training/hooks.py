"""Training hooks: code that runs as training goes, without touching the loop.

Stable-Baselines3's `BaseCallback` is the model: subclass `TrainingHook`, override the events you
need, and pass instances to `Trainer(..., hooks=[...])` (or `Trainer.resume`). Each event gets
the trainer (its `config`, `step`, `run_dir`, `last_eval`, `current_weights`) and the record the
trainer has just written to the run, so a hook sees exactly what the run stores. The command
line's progress bar is one hook, the TensorBoard writer (`TensorBoardHook`) another.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from cac_explain.runs.tensorboard import EventWriter, record_scalars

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


class TensorBoardHook(TrainingHook):
    """Every record the run stores, written as TensorBoard scalars into `logdir` as it is
    stored (the tags of `runs.tensorboard`, which `export --format tensorboard` writes too).
    A resumed session starts a new event file whose first event tells TensorBoard to drop what
    an earlier session wrote after the resume step (records the run itself dropped too)."""

    def __init__(self, logdir: str | os.PathLike[str]) -> None:
        from cac_explain.extras import require

        require(
            "tensorboard", "TensorBoard event files"
        )  # before training, not at its first record
        self.logdir = logdir
        self._writer: EventWriter | None = None

    def on_training_start(self, trainer: Trainer) -> None:
        self._writer = EventWriter(self.logdir)
        # The session's first record comes after the step it resumed from.
        self._writer.start(trainer.step + 1)

    def _write(self, trainer: Trainer, stream: str, record: dict[str, Any]) -> None:
        if self._writer is not None:
            scalars = record_scalars(stream, record, trainer.task.action_names)
            self._writer.scalars(record["step"], scalars)

    def on_train_record(self, trainer: Trainer, record: dict[str, Any], progress: Progress) -> None:
        self._write(trainer, "train", record)

    def on_causal_step(self, trainer: Trainer, record: dict[str, Any]) -> None:
        self._write(trainer, "timeline", record)

    def on_evaluation(self, trainer: Trainer, record: dict[str, Any]) -> None:
        self._write(trainer, "eval", record)

    def on_checkpoint(self, trainer: Trainer, step: int) -> None:
        if self._writer is not None:
            self._writer.flush()

    def on_training_end(self, trainer: Trainer) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None
