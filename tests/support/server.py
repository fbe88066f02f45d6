"""A real `cac-explain serve` subprocess on a free loopback port, and its answers."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import urllib.error
import urllib.request
from dataclasses import dataclass
from pathlib import Path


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
