"""Dashboard latency under load: many pages scrubbing through stages at once, each with its
live-update stream open, against a real `cac-explain serve` process on loopback.

    python benchmarks/serve_load.py [RUN_OR_FOLDER] [--clients 50] [--seconds 60]

Default runs: the shipped runs in checkpoints/. Each client is one page on one keep-alive
connection, one request in flight (so at most --clients requests at once): it opens a run as
web/app.js does (run list, run, timeline, metrics, stages, checkpoints), then scrubs through a
random stage, asking for each interval's view (`intervals/{step}?top=8`) and the scene status
of its checkpoint as web/scene.js does, then picks another run and stage. Beside each client an
EventSource-like subscriber holds /api/events open; it counts as an error if it gets no first
event or its stream ends before the time is up. The baseline is one such client alone on the
same server, just before. The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import http.client
import json
import random
import socket
import statistics
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
REQUEST_TIMEOUT_S = 30.0
BASELINE_SECONDS = 10.0


def start_server(run: Path) -> tuple[subprocess.Popen[str], str]:
    process = subprocess.Popen(
        [sys.executable, "-m", "cac_explain", "serve", str(run), "--port", "0"],
        stdout=subprocess.PIPE,
        text=True,
    )
    assert process.stdout is not None
    line = process.stdout.readline().strip()
    if not line.startswith("cac-explain serve: http://"):
        process.kill()
        raise SystemExit(f"serve did not start: {line!r}")
    return process, line.split()[2].removeprefix("http://").rstrip("/")


@dataclass
class Tally:
    """What the clients saw: latencies in ms (list appends are atomic under the GIL), and
    errors by kind (counted under the lock)."""

    latencies_ms: list[float] = field(default_factory=list)
    errors: dict[str, int] = field(default_factory=dict)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def error(self, kind: str) -> None:
        with self.lock:
            self.errors[kind] = self.errors.get(kind, 0) + 1


class Page:
    """One dashboard page: its connection and the runs it knows."""

    def __init__(self, address: str, tally: Tally, rng: random.Random) -> None:
        self.address, self.tally, self.rng = address, tally, rng
        self.connection = http.client.HTTPConnection(address, timeout=REQUEST_TIMEOUT_S)

    def get(self, path: str) -> object | None:
        started = time.perf_counter()
        try:
            self.connection.request("GET", path, headers={"Accept": "application/json"})
            reply = self.connection.getresponse()
            body = reply.read()
        except (OSError, http.client.HTTPException) as error:
            self.tally.error(type(error).__name__)
            self.connection.close()
            self.connection = http.client.HTTPConnection(self.address, timeout=REQUEST_TIMEOUT_S)
            return None
        self.tally.latencies_ms.append((time.perf_counter() - started) * 1000)
        if reply.status != 200:
            self.tally.error(f"HTTP {reply.status}")
            return None
        return json.loads(body)

    def scrub(self, deadline: float) -> None:
        """Open a run, scrub through one of its stages; repeat until ``deadline``."""
        while time.monotonic() < deadline:
            runs = self.get("/api/runs")
            if not runs:
                continue
            base = f"/api/runs/{self.rng.choice(runs)['id']}"
            self.get(base)
            timeline = self.get(f"{base}/timeline")
            self.get(f"{base}/metrics")
            stages = self.get(f"{base}/stages")
            self.get(f"{base}/checkpoints")
            if not timeline or not stages:
                continue
            steps = timeline["steps"]
            spans = [(s["start_step"], s["end_step"]) for s in stages["stages"]] or [
                (steps[0], steps[-1])
            ]
            start, end = self.rng.choice(spans)
            for step in [s for s in steps if start <= s <= end]:
                if time.monotonic() >= deadline:
                    return
                view = self.get(f"{base}/intervals/{step}?top=8")
                if view and view.get("checkpoint_step") is not None:
                    self.get(f"{base}/scenes/{view['checkpoint_step']}")

    def close(self) -> None:
        self.connection.close()


def subscribe(address: str, tally: Tally, deadline: float, ready: threading.Event) -> None:
    """Hold /api/events open until ``deadline``, as the page's EventSource does."""
    host, _, port = address.rpartition(":")
    try:
        with socket.create_connection((host, int(port)), timeout=REQUEST_TIMEOUT_S) as stream:
            stream.sendall(
                f"GET /api/events HTTP/1.1\r\nHost: {address}\r\n"
                "Accept: text/event-stream\r\n\r\n".encode()
            )
            received = b""
            while b"event: runs" not in received:
                chunk = stream.recv(4096)
                if not chunk:
                    tally.error("event stream closed before its first event")
                    return
                received += chunk
            ready.set()
            stream.settimeout(0.5)
            while time.monotonic() < deadline:
                try:
                    if not stream.recv(4096):
                        tally.error("event stream closed early")
                        return
                except TimeoutError:
                    continue
    except OSError as error:
        tally.error(f"event stream: {type(error).__name__}")
    finally:
        ready.set()


def run_clients(address: str, clients: int, seconds: float, seed: int) -> tuple[Tally, float]:
    """``clients`` scrubbing pages, each with a subscriber, for ``seconds``; returns what they
    saw and the wall time."""
    tally = Tally()
    deadline = time.monotonic() + seconds
    threads, pages = [], []
    for index in range(clients):
        ready = threading.Event()
        subscriber = threading.Thread(target=subscribe, args=(address, tally, deadline, ready))
        subscriber.start()
        ready.wait(REQUEST_TIMEOUT_S)
        page = Page(address, tally, random.Random(seed + index))
        pages.append(page)
        threads += [subscriber, threading.Thread(target=page.scrub, args=(deadline,))]
        threads[-1].start()
    started = time.monotonic()
    for thread in threads:
        thread.join()
    for page in pages:
        page.close()
    return tally, time.monotonic() - started


def summary(tally: Tally, wall_seconds: float) -> dict[str, float | int]:
    ordered = sorted(tally.latencies_ms)
    if not ordered:
        return {"requests": 0, "errors": sum(tally.errors.values())}
    p99 = ordered[min(len(ordered) - 1, round(0.99 * (len(ordered) - 1)))]
    return {
        "requests": len(ordered),
        "requests_per_s": round(len(ordered) / wall_seconds, 1),
        "p50_ms": round(statistics.median(ordered), 2),
        "p99_ms": round(p99, 2),
        "errors": sum(tally.errors.values()),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", nargs="?", type=Path, default=REPO / "checkpoints")
    parser.add_argument("--clients", type=int, default=50)
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    process, address = start_server(args.run)
    try:
        baseline_tally, baseline_wall = run_clients(
            address, 1, min(BASELINE_SECONDS, args.seconds), args.seed
        )
        load_tally, load_wall = run_clients(address, args.clients, args.seconds, args.seed)
        alive = process.poll() is None
    finally:
        process.terminate()
        process.wait(timeout=10)

    baseline, load = summary(baseline_tally, baseline_wall), summary(load_tally, load_wall)
    result = {
        "benchmark": "serve_load",
        "runs": str(args.run),
        "clients": args.clients,
        "event_subscribers": args.clients,
        "seconds": args.seconds,
        "baseline_one_client": baseline,
        "load": load,
        "p50_ratio": round(load["p50_ms"] / baseline["p50_ms"], 2) if load["requests"] else None,
        "p99_ratio": round(load["p99_ms"] / baseline["p99_ms"], 2) if load["requests"] else None,
        "error_kinds": {**baseline_tally.errors, **load_tally.errors},
        "server_alive": alive,
    }
    print(
        f"1 client: p50/p99 {baseline.get('p50_ms')}/{baseline.get('p99_ms')} ms; "
        f"{args.clients} clients + {args.clients} event streams: p50/p99 "
        f"{load.get('p50_ms')}/{load.get('p99_ms')} ms, {load.get('requests_per_s')} req/s, "
        f"{load['errors'] + baseline['errors']} errors"
    )
    print(json.dumps(result))
    return 0 if alive and not result["error_kinds"] else 1


if __name__ == "__main__":
    sys.exit(main())
