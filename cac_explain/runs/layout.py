"""Names inside a run directory, and the writer lock's state (atomic writes: `runs/atomic.py`)."""

from __future__ import annotations

import fcntl
import os
import re
from pathlib import Path

FORMAT_VERSION = 1
RUN_FILE = "run.json"
LOCK_FILE = ".writer.lock"
STREAMS = ("timeline", "eval", "train")
CHECKPOINT_DIR = "checkpoints"
RESUME_DIR = "resume"
# What readers add beside the trainer's files: stored interventional checks
# (`explain.stage_checks`), post hoc evaluations (`runs.posthoc`), and the render cache
# (`rendering.cache`: one folder of recorded rollouts, each frames folder marked complete by its
# info file).
CHECKS_DIR = "checks"
POSTHOC_DIR = "posthoc"
ROLLOUTS_DIR = "rollouts"
FRAMES_INFO = "frames.json"

_POLICY_NAME = re.compile(r"^policy-(\d{9})\.safetensors$")
_RESUME_NAME = re.compile(r"^state-(\d{9})\.json$")


def stream_path(run_dir: Path, stream: str) -> Path:
    if stream not in STREAMS:
        raise ValueError(f"unknown record stream {stream!r}; the streams are {STREAMS}")
    return run_dir / f"{stream}.jsonl"


def policy_path(run_dir: Path, step: int) -> Path:
    return run_dir / CHECKPOINT_DIR / f"policy-{step:09d}.safetensors"


def posthoc_path(run_dir: Path, protocol: str, step: int) -> Path:
    """The post hoc evaluation of the checkpoint at ``step`` under ``protocol``
    (`runs.posthoc`)."""
    return run_dir / POSTHOC_DIR / f"{protocol}-{step:09d}.json"


def resume_paths(run_dir: Path, step: int) -> tuple[Path, Path]:
    """The (tensors, json) pair of the resume state at ``step``; the json is written last."""
    stem = run_dir / RESUME_DIR / f"state-{step:09d}"
    return stem.with_suffix(".safetensors"), stem.with_suffix(".json")


def _steps_matching(folder: Path, pattern: re.Pattern[str]) -> list[tuple[int, Path]]:
    if not folder.is_dir():
        return []
    found = []
    for entry in folder.iterdir():
        match = pattern.match(entry.name)
        if match:
            found.append((int(match.group(1)), entry))
    return sorted(found)


def is_run(path: Path) -> bool:
    """Whether `path` is a run directory (it holds a run.json)."""
    return (Path(path) / RUN_FILE).is_file()


def policy_checkpoints(run_dir: Path) -> list[tuple[int, Path]]:
    return _steps_matching(run_dir / CHECKPOINT_DIR, _POLICY_NAME)


def resume_markers(run_dir: Path) -> list[tuple[int, Path]]:
    """(step, json path) of every resume state whose json was written, oldest first."""
    return _steps_matching(run_dir / RESUME_DIR, _RESUME_NAME)


def held_flock_inodes() -> set[tuple[int, int, int]] | None:
    """(major, minor, inode) of every file with a flock held, from /proc/locks; None off Linux.

    Reading /proc/locks observes the locks without taking one: a probe by flock would, for an
    instant, make a trainer starting at that moment fail with RunLockedError.
    """
    try:
        text = Path("/proc/locks").read_text()
    except OSError:
        return None
    held = set()
    for line in text.splitlines():
        fields = line.split()
        # "1: FLOCK  ADVISORY  WRITE 12841 fe:00:2146369 0 EOF"; blocked waiters are marked "->".
        if len(fields) < 6 or fields[1] != "FLOCK":
            continue
        try:
            major, minor, inode = fields[5].split(":")
            held.add((int(major, 16), int(minor, 16), int(inode)))
        except ValueError:
            continue
    return held


def writer_lock_held(run_dir: Path, held: set[tuple[int, int, int]] | None = None) -> bool:
    """Whether a trainer is writing the run now (it holds the run's writer lock). `held`:
    `held_flock_inodes()` read once for many runs."""
    if held is None:
        held = held_flock_inodes()
    lock = run_dir / LOCK_FILE
    try:
        stat = lock.stat()
    except OSError:
        return False
    if held is not None:
        return (os.major(stat.st_dev), os.minor(stat.st_dev), stat.st_ino) in held
    try:
        fd = os.open(lock, os.O_RDONLY)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)  # also releases the probe's lock
    return False
