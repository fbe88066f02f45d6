"""A short real run and a real `cac-explain serve` subprocess on a free loopback port."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import threading
import urllib.error
import urllib.request
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

from cac_explain.training import Trainer, preset_config

RUN_STEPS = 400


def short_config(total_steps: int = RUN_STEPS):
    return preset_config(
        "paper",
        task_id="metaworld/reach-v3",
        algo="cac",
        total_steps=total_steps,
        learning_starts=100,
        causal_interval=100,
        causal_samples=100,
        eval_every=200,
        eval_episodes=1,
        checkpoint_every=200,
        train_log_every=100,
        agent={"hidden_sizes": [32, 32], "batch_size": 32},
    )


@pytest.fixture(scope="session")
def trained_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Intervals at 100..400, evaluations and checkpoints at 200 and 400."""
    path = tmp_path_factory.mktemp("runs") / "reach-cac"
    Trainer(short_config(), path).run()
    return path


@dataclass
class Response:
    status: int
    headers: dict[str, str]
    body: bytes

    def json(self):
        return json.loads(self.body)


class Server:
    """`python -m cac_explain serve ARGS --port 0` until stopped; knows its base URL."""

    def __init__(self, *args: str | Path) -> None:
        command = [sys.executable, "-m", "cac_explain", "serve", *map(str, args), "--port", "0"]
        self.process = subprocess.Popen(
            command,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )
        first_line = self._first_line(timeout=60)
        if not first_line.startswith("cac-explain serve: http://127.0.0.1:"):
            self.stop()
            raise RuntimeError(f"serve did not start: {first_line!r} {self.process.stderr.read()}")
        self.url = first_line.split()[2].rstrip("/")

    def _first_line(self, timeout: float) -> str:
        lines: list[str] = []
        reader = threading.Thread(target=lambda: lines.append(self.process.stdout.readline()))
        reader.start()
        reader.join(timeout)
        return lines[0].strip() if lines else ""

    def get(self, path: str, headers: dict[str, str] | None = None) -> Response:
        return self.request("GET", path, headers)

    def post(self, path: str, headers: dict[str, str] | None = None) -> Response:
        return self.request("POST", path, headers)

    def request(self, method: str, path: str, headers: dict[str, str] | None = None) -> Response:
        request = urllib.request.Request(self.url + path, headers=headers or {}, method=method)
        try:
            with urllib.request.urlopen(request, timeout=10) as reply:
                return Response(reply.status, dict(reply.headers), reply.read())
        except urllib.error.HTTPError as error:
            return Response(error.code, dict(error.headers), error.read())

    def stop(self) -> None:
        self.process.terminate()
        try:
            self.process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()


@pytest.fixture()
def start_server() -> Iterator[Callable[..., Server]]:
    """``start_server(*args)`` starts one more server; each is stopped after the test."""
    started: list[Server] = []

    def start(*args: str | Path) -> Server:
        started.append(Server(*args))
        return started[-1]

    yield start
    for each in started:
        each.stop()


@pytest.fixture(scope="session")
def server(trained_run: Path) -> Iterator[Server]:
    started = Server(trained_run)
    yield started
    started.stop()


@pytest.fixture()
def growing_folder(trained_run: Path, tmp_path: Path) -> Path:
    """A folder holding a copy of the trained run, for tests that append to it."""
    folder = tmp_path / "live"
    shutil.copytree(trained_run, folder / "reach-cac")
    return folder
