"""Real runs with reward-term fits: a tiny Reacher-v5 run trained here (its terms `dist` and
`ctrl`, fitted at every causal step), and a copy of a shipped hammer run fitted post hoc."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from support.runs import shipped_copy, tiny_reacher_config

from cac_explain.cli import main
from cac_explain.training import Trainer, TrainingHook

REACHER_STEPS = (100, 200, 300)  # its causal steps and checkpoints
# The hammer study's CAC seed 2: the checkpoints of its last two stages (430k-470k, 470k-500k).
HAMMER_STEPS = (450_000, 475_000, 500_000)


def train_reacher(path: Path, hooks: Sequence[TrainingHook] = ()) -> Path:
    """300 steps of CAC on gym/Reacher-v5 (an additive reward of `dist` and `ctrl`): a causal
    step with 5 bootstrap resamples, a checkpoint every 100 steps, one evaluation at the end."""
    config = tiny_reacher_config()
    Trainer(config, path, hooks=list(hooks)).run()
    return path


def fit_post_hoc(path: Path, steps: tuple[int, ...], samples: int) -> Path:
    """`cac-explain term-weights` on the checkpoints `steps` of the run at `path`."""
    argv = ["term-weights", str(path), "--steps", ",".join(map(str, steps)),
            "--samples", str(samples), "--workers", "1", "--no-progress"]  # fmt: skip
    assert main(argv) == 0
    return path


def hammer_with_post_hoc_fits(folder: Path) -> Path:
    """A copy of the shipped hammer-v3-cac-s2 (never the shipped run itself) with only its
    `HAMMER_STEPS` checkpoints fitted post hoc, on 1000 transitions each."""
    copy = shipped_copy("cac", 2, folder / "hammer-v3-cac-s2", term_fits=False)
    return fit_post_hoc(copy, HAMMER_STEPS, samples=1000)
