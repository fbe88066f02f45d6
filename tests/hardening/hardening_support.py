"""Runs and servers for the hardening tests: small and huge runs written by the run store itself,
a real `cac-explain serve` process, and an HTTP client that sends request targets byte for byte.

A module of its own (not conftest.py): the test files import it by name, and every test folder's
conftest.py is a module called `conftest`.
"""

from __future__ import annotations

import json
import os
import random
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

# Meta-World's hammer task: real names, and the rendering tests already record this task fast.
TASK_ID = "metaworld/hammer-v3"
SMALL_INTERVALS = 20
# Steps 0, 1, 2: Hypothesis tries small integers first, so the fuzzer reaches real checkpoints.
SMALL_CHECKPOINTS = (0, 1, 2)
RENDERED_CHECKPOINT = 0
RENDERED_FRAMES = 3
SERVE_START_TIMEOUT = 90.0


def _names() -> tuple[list[str], list[str]]:
    from cac_explain.envs.metaworld import ACTION_NAMES, OBSERVATION_NAMES

    return list(ACTION_NAMES), list(OBSERVATION_NAMES)


def timeline_record(step: int, rng: random.Random, n_actions: int, n_observations: int) -> dict:
    """A causal interval as the trainer writes one: weights with mean 1, coefficients, method."""
    raw = [rng.uniform(0.5, 1.5) for _ in range(n_actions)]
    mean = sum(raw) / n_actions
    return {
        "step": step,
        "weights": [value / mean for value in raw],
        "action_coefficients": [rng.gauss(0.0, 1.0) for _ in range(n_actions)],
        "observation_coefficients": [rng.gauss(0.0, 1.0) for _ in range(n_observations)],
        "n_samples": 100,
        "method": "direct_lingam",
        "applied": True,
        "fallback_reason": None,
    }


def eval_record(step: int, rng: random.Random) -> dict:
    return {
        "step": step,
        "mean_return": rng.uniform(0.0, 100.0),
        "success_rate": rng.choice([0.0, 1.0]),
        "episode_lengths": [500],
        "reward_components": {"grasp_success": rng.random(), "in_place_reward": rng.random()},
    }


def write_small_run(path: Path, *, seed: int = 0) -> Path:
    """Intervals at steps 0..19, evaluations every 5 steps, real (untrained) SAC policies at
    steps 0, 1 and 2: every endpoint has data, and no training is paid for."""
    from cac_explain.agents import SACConfig, make_agent
    from cac_explain.runs import RunWriter

    actions, observations = _names()
    config = SACConfig(hidden_sizes=(32, 32))
    rng = random.Random(seed)
    with RunWriter.create(
        path,
        task_id=TASK_ID,
        algo="cac",
        config={"agent": config.to_dict(), "total_steps": SMALL_INTERVALS},
        seed=seed,
        action_names=actions,
        observation_names=observations,
    ) as writer:
        for step in range(SMALL_INTERVALS):
            writer.append_timeline(timeline_record(step, rng, len(actions), len(observations)))
            if step % 5 == 4:
                writer.append_eval(eval_record(step, rng))
                writer.append_train({"step": step, "critic_loss": rng.random()})
        for index, step in enumerate(SMALL_CHECKPOINTS):
            agent = make_agent("cac", len(observations), len(actions), config, seed=index)
            writer.save_policy(step, agent.policy_state_dict(), {"policy": agent.policy_config()})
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

    from cac_explain.runs import RunWriter

    actions, observations = _names()
    rng = random.Random(1)
    interval = 100
    total = intervals * interval
    with RunWriter.create(
        path,
        task_id=TASK_ID,
        algo="cac",
        config={"total_steps": total},
        seed=1,
        action_names=actions,
        observation_names=observations,
    ) as writer:
        checkpoint_every = total // checkpoints
        tensors = {"layer.weight": torch.zeros(4, 4)}
        for index in range(1, intervals + 1):
            step = index * interval
            writer.append_timeline(timeline_record(step, rng, len(actions), len(observations)))
            if step % checkpoint_every == 0:
                writer.append_eval(eval_record(step, rng))
                writer.save_policy(step, tensors)
    return path


@dataclass
class Reply:
    status: int
    headers: dict[str, str]
    body: bytes

    def json(self) -> Any:
        return json.loads(self.body)

    @property
    def detail(self) -> str:
        """The error message of a FastAPI error reply (what a person reads)."""
        detail = self.json()["detail"]
        return detail if isinstance(detail, str) else json.dumps(detail)


def raw_request(
    host: str, port: int, target: bytes, *, method: bytes = b"GET", timeout: float = 10.0
) -> Reply:
    """Send ``target`` exactly as given (no normalisation, no quoting: urllib would refuse a
    NUL and fold ``..``) and read the whole reply of a ``Connection: close`` request."""
    request = (
        method + b" " + target + b" HTTP/1.1\r\nHost: " + host.encode() + b"\r\n"
        b"Content-Length: 0\r\nConnection: close\r\n\r\n"
    )
    with socket.create_connection((host, port), timeout=timeout) as connection:
        connection.sendall(request)
        chunks = []
        while chunk := connection.recv(65536):
            chunks.append(chunk)
    head, _, body = b"".join(chunks).partition(b"\r\n\r\n")
    status_line, *header_lines = head.decode("latin-1").split("\r\n")
    headers = {}
    for line in header_lines:
        name, _, value = line.partition(":")
        headers[name.strip().lower()] = value.strip()
    if headers.get("transfer-encoding") == "chunked":
        body = _unchunk(body)
    return Reply(int(status_line.split()[1]), headers, body)


def _unchunk(data: bytes) -> bytes:
    out = bytearray()
    while data:
        size_line, _, rest = data.partition(b"\r\n")
        size = int(size_line.split(b";")[0], 16)
        if size == 0:
            break
        out += rest[:size]
        data = rest[size + 2 :]
    return bytes(out)


@dataclass
class ServeProcess:
    """`python -m cac_explain serve ARGS --port 0`; knows the address it printed and keeps
    everything it wrote (stderr holds the reader's warnings)."""

    args: tuple[str, ...]
    process: subprocess.Popen[str] = field(init=False)
    url: str = field(init=False)
    host: str = field(init=False)
    port: int = field(init=False)
    stdout_lines: list[str] = field(init=False, default_factory=list)
    stderr_lines: list[str] = field(init=False, default_factory=list)

    def __post_init__(self) -> None:
        command = [sys.executable, "-m", "cac_explain", "serve", *self.args, "--port", "0"]
        self.process = subprocess.Popen(
            command,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )
        started = threading.Event()
        threading.Thread(target=self._pump_stdout, args=(started,), daemon=True).start()
        threading.Thread(target=self._pump_stderr, daemon=True).start()
        if not started.wait(SERVE_START_TIMEOUT):
            self.stop()
            raise RuntimeError(f"serve did not start: {self.stdout_lines} {self.stderr_lines}")
        line = next(line for line in self.stdout_lines if line.startswith("cac-explain serve:"))
        self.url = line.split()[2].rstrip("/")
        address = self.url.removeprefix("http://")
        host, _, port = address.rpartition(":")
        self.host, self.port = host.strip("[]"), int(port)

    def _pump_stdout(self, started: threading.Event) -> None:
        assert self.process.stdout is not None
        for line in self.process.stdout:
            self.stdout_lines.append(line.rstrip("\n"))
            if line.startswith("cac-explain serve:"):
                started.set()

    def _pump_stderr(self) -> None:
        assert self.process.stderr is not None
        for line in self.process.stderr:
            self.stderr_lines.append(line.rstrip("\n"))

    def get(self, target: str | bytes, *, method: bytes = b"GET") -> Reply:
        raw = target if isinstance(target, bytes) else target.encode()
        return raw_request(self.host, self.port, raw, method=method)

    def stop(self) -> None:
        self.process.terminate()
        try:
            self.process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()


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
