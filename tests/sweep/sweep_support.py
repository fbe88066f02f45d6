"""Tiny trial settings and a worker killer for the sweep tests."""

from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path

from cac_explain.runs.layout import LOCK_FILE, resume_markers

# Networks and intervals small enough that a trial trains in seconds on one core.
TINY_SETS = [
    "learning_starts=100",
    "random_steps=100",
    "causal_interval=100",
    "causal_samples=100",
    "eval_every=150",
    "eval_episodes=1",
    "checkpoint_every=150",
    "train_log_every=50",
    "agent.hidden_sizes=[32,32]",
    "agent.batch_size=32",
]


def set_args(*extra: str) -> list[str]:
    """``--set`` options of the tiny settings (``extra`` after them, so it wins)."""
    return [option for value in (*TINY_SETS, *extra) for option in ("--set", value)]


def lock_holder(run_dir: Path) -> int | None:
    """The pid holding the run's writer flock, from /proc/locks; None while no one does."""
    try:
        stat = (run_dir / LOCK_FILE).stat()
    except FileNotFoundError:
        return None
    key = f"{os.major(stat.st_dev):02x}:{os.minor(stat.st_dev):02x}:{stat.st_ino}"
    for line in Path("/proc/locks").read_text().splitlines():
        fields = line.split()
        if len(fields) > 5 and fields[1] == "FLOCK" and fields[5] == key:
            return int(fields[4])
    return None


class WorkerKiller(threading.Thread):
    """Once the run has a complete resume state at ``after_step`` or later, SIGKILLs the process
    writing it (the Ray worker training it): a crash, not an exception the trainer could catch.
    (The policy checkpoint alone is not enough: its resume state is written after it.)"""

    def __init__(self, run_dir: Path, after_step: int, timeout: float = 120.0) -> None:
        super().__init__(daemon=True)
        self.run_dir, self.after_step, self.timeout = run_dir, after_step, timeout
        self.killed_pid: int | None = None
        self.killed_at_step: int | None = None

    def run(self) -> None:
        deadline = time.monotonic() + self.timeout
        while time.monotonic() < deadline:
            states = resume_markers(self.run_dir)
            if states and states[-1][0] >= self.after_step:
                pid = lock_holder(self.run_dir)
                if pid is not None:
                    os.kill(pid, signal.SIGKILL)
                    self.killed_pid, self.killed_at_step = pid, states[-1][0]
                    return
            time.sleep(0.02)
