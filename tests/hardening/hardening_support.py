"""Runs for the hardening tests, written by the run store itself: a small one with every kind of
record and real policies, a huge one; and the helpers to inspect a `cac-explain serve` process
(the process itself is `support.server.Server`).

A module of its own (not conftest.py): the test files import it by name, and every test folder's
conftest.py is a module called `conftest`.
"""

from __future__ import annotations

import os
import random
import socket
import time
from pathlib import Path
from typing import Any

from support.runs import HAMMER, SMALL_AGENT, RunBuilder

# Meta-World's hammer task: real names, and the rendering tests already record this task fast.
TASK_ID = HAMMER
SMALL_INTERVALS = 20
# Steps 0, 1, 2: Hypothesis tries small integers first, so the fuzzer reaches real checkpoints.
SMALL_CHECKPOINTS = (0, 1, 2)
RENDERED_CHECKPOINT = 0
RENDERED_FRAMES = 3


def random_interval(run: RunBuilder, step: int, rng: random.Random) -> None:
    """A causal interval as the trainer writes one: weights with mean 1, coefficients, method."""
    n_actions, n_observations = len(run.writer.action_names), len(run.writer.observation_names)
    raw = [rng.uniform(0.5, 1.5) for _ in range(n_actions)]
    mean = sum(raw) / n_actions
    run.interval(
        step,
        [value / mean for value in raw],
        [rng.gauss(0.0, 1.0) for _ in range(n_actions)],
        [rng.gauss(0.0, 1.0) for _ in range(n_observations)],
        n_samples=100,
        method="direct_lingam",
        applied=True,
        fallback_reason=None,
    )


def random_evaluation(run: RunBuilder, step: int, rng: random.Random) -> None:
    run.evaluation(
        step,
        mean_return=rng.uniform(0.0, 100.0),
        success_rate=rng.choice([0.0, 1.0]),
        episode_lengths=[500],
        reward_components={"grasp_success": rng.random(), "in_place_reward": rng.random()},
    )


def write_small_run(path: Path, *, seed: int = 0) -> Path:
    """Intervals at steps 0..19, evaluations every 5 steps, real (untrained) SAC policies at
    steps 0, 1 and 2: every endpoint has data, and no training is paid for."""
    rng = random.Random(seed)
    config = {"agent": SMALL_AGENT.to_dict(), "total_steps": SMALL_INTERVALS}
    with RunBuilder(path, task_id=TASK_ID, config=config, seed=seed) as run:
        for step in range(SMALL_INTERVALS):
            random_interval(run, step, rng)
            if step % 5 == 4:
                random_evaluation(run, step, rng)
                run.train(step, critic_loss=rng.random())
        for index, step in enumerate(SMALL_CHECKPOINTS):
            run.policy(step, seed=index)
    return path


def render_first_checkpoint(run: Path) -> Path:
    """Record and render a few frames of checkpoint 0 at the server's frame size (real MuJoCo);
    returns the frames folder."""
    from cac_explain.rendering import RolloutCache

    cache = RolloutCache(run)
    cache.record(RENDERED_CHECKPOINT, max_steps=RENDERED_FRAMES)
    return cache.render(RENDERED_CHECKPOINT)


def write_huge_run(path: Path, *, intervals: int = 10_000, checkpoints: int = 200) -> Path:
    """A long run (the issue's 10k intervals and 200 checkpoints) with tiny policy tensors: the
    server's cost is in the records and the checkpoint list, not in the tensors' size."""
    import torch

    rng = random.Random(1)
    interval = 100
    total = intervals * interval
    checkpoint_every = total // checkpoints
    tensors = {"layer.weight": torch.zeros(4, 4)}
    with RunBuilder(path, task_id=TASK_ID, config={"total_steps": total}, seed=1) as run:
        for index in range(1, intervals + 1):
            step = index * interval
            random_interval(run, step, rng)
            if step % checkpoint_every == 0:
                random_evaluation(run, step, rng)
                run.policy(step, tensors)
    return path


def listening_addresses(pid: int) -> list[tuple[str, int]]:
    """(address, port) of every TCP socket that process ``pid`` listens on, from /proc: what the
    kernel bound, not what the program printed."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[len("socket:[") : -1])
    found = []
    for table, width in (("tcp", 8), ("tcp6", 32)):
        path = Path(f"/proc/{pid}/net/{table}")
        if not path.exists():
            continue
        for line in path.read_text().splitlines()[1:]:
            fields = line.split()
            local, state, inode = fields[1], fields[3], fields[9]
            if state != "0A" or inode not in inodes:  # 0A: LISTEN
                continue
            hex_address, hex_port = local.split(":")
            found.append((_address(hex_address, width), int(hex_port, 16)))
    return found


def _address(hex_address: str, width: int) -> str:
    """/proc/net/tcp{,6} addresses: 32-bit words in host (little-endian) byte order."""
    raw = bytes.fromhex(hex_address)
    words = b"".join(raw[i : i + 4][::-1] for i in range(0, len(raw), 4))
    family = socket.AF_INET if width == 8 else socket.AF_INET6
    return socket.inet_ntop(family, words)


def wait_for(condition: Any, timeout: float, message: str) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(message)
        time.sleep(0.05)
