"""A real `cac-explain serve` subprocess on a free port, and requests sent to it byte for byte."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

START_TIMEOUT = 90.0
ANNOUNCEMENT = "cac-explain serve:"  # what serve prints before its address once it listens
# The command line's entry point, as a script's last lines (after a set-up of its own).
CLI_MAIN = "\nimport sys\nfrom cac_explain.cli import main\nsys.exit(main(sys.argv[1:]))\n"


@dataclass
class Response:
    status: int
    headers: dict[str, str]  # names in lower case
    body: bytes

    def json(self) -> Any:
        return json.loads(self.body)

    @property
    def detail(self) -> str:
        """The error message of a FastAPI error reply (what a person reads)."""
        detail = self.json()["detail"]
        return detail if isinstance(detail, str) else json.dumps(detail)


def raw_request(
    host: str,
    port: int,
    target: bytes,
    *,
    method: bytes = b"GET",
    headers: dict[str, str] | None = None,
    timeout: float = 10.0,
) -> Response:
    """Send ``target`` exactly as given (no normalisation, no quoting: urllib would refuse a
    NUL and fold ``..``) and read the whole reply of a ``Connection: close`` request."""
    lines = [f"Host: {host}", "Content-Length: 0", "Connection: close"]
    lines += [f"{name}: {value}" for name, value in (headers or {}).items()]
    head = "".join(line + "\r\n" for line in lines).encode("latin-1")
    request = method + b" " + target + b" HTTP/1.1\r\n" + head + b"\r\n"
    with socket.create_connection((host, port), timeout=timeout) as connection:
        connection.sendall(request)
        chunks = []
        while chunk := connection.recv(65536):
            chunks.append(chunk)
    head, _, body = b"".join(chunks).partition(b"\r\n\r\n")
    status_line, *header_lines = head.decode("latin-1").split("\r\n")
    reply_headers = {}
    for line in header_lines:
        name, _, value = line.partition(":")
        reply_headers[name.strip().lower()] = value.strip()
    if reply_headers.get("transfer-encoding") == "chunked":
        body = _unchunk(body)
    return Response(int(status_line.split()[1]), reply_headers, body)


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


class Server:
    """`python -m cac_explain serve ARGS --port 0` until stopped (or the end of a ``with``
    block): knows the address it printed (`url`, `host`, `port`) and keeps everything it wrote
    (`stdout_lines`, `stderr_lines`; stderr holds the reader's warnings). `warm_cache`: let
    serve render checkpoints in the background at start (off, so tests see only what they
    asked for)."""

    def __init__(
        self, *args: str | Path, warm_cache: bool = False, setup: str | None = None
    ) -> None:
        # `setup`: Python run in the server's process before the command line is built (an
        # extension that adds to the package's tables).
        launcher = ["-m", "cac_explain"] if setup is None else ["-c", setup + CLI_MAIN]
        command = [sys.executable, *launcher, "serve", *map(str, args), "--port", "0"]
        if not warm_cache:
            command.append("--no-warm-cache")
        self.stdout_lines: list[str] = []
        self.stderr_lines: list[str] = []
        self.process = subprocess.Popen(
            command,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )
        announced = threading.Event()
        threading.Thread(target=self._pump_stdout, args=(announced,), daemon=True).start()
        stderr = threading.Thread(target=self._pump_stderr, daemon=True)
        stderr.start()
        announced.wait(START_TIMEOUT)
        line = next((line for line in self.stdout_lines if line.startswith(ANNOUNCEMENT)), None)
        if line is None:
            self.stop()
            stderr.join(timeout=5)
            raise RuntimeError(f"serve did not start: {self.stdout_lines} {self.stderr_lines}")
        self.url = line.split()[2].rstrip("/")
        host, _, port = self.url.removeprefix("http://").rpartition(":")
        self.host, self.port = host.strip("[]"), int(port)

    def _pump_stdout(self, announced: threading.Event) -> None:
        for line in self.process.stdout:
            self.stdout_lines.append(line.rstrip("\n"))
            if line.startswith(ANNOUNCEMENT):
                announced.set()
        announced.set()  # serve exited without announcing an address

    def _pump_stderr(self) -> None:
        for line in self.process.stderr:
            self.stderr_lines.append(line.rstrip("\n"))

    def request(
        self, method: str | bytes, target: str | bytes, headers: dict[str, str] | None = None
    ) -> Response:
        """``method`` and ``target`` go out as given (see `raw_request`)."""
        method, target = (x.encode() if isinstance(x, str) else x for x in (method, target))
        return raw_request(self.host, self.port, target, method=method, headers=headers)

    def get(self, target: str | bytes, headers: dict[str, str] | None = None) -> Response:
        return self.request(b"GET", target, headers)

    def post(self, target: str | bytes, headers: dict[str, str] | None = None) -> Response:
        return self.request(b"POST", target, headers)

    def stop(self) -> None:
        self.process.terminate()
        try:
            self.process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()

    def __enter__(self) -> Server:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.stop()
