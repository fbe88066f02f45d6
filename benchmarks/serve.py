"""Dashboard API latency and server start time, against a real `cac-explain serve` process.

    python benchmarks/serve.py [RUN_OR_FOLDER] [--requests N]

Default run: the shipped runs in checkpoints/. Start time is from launching the process to the
first answered /api/runs (Python, torch and FastAPI imports, opening the runs). Latencies are
over one keep-alive connection, as the page makes them: "cached" once each response was built
(the page's steady state), "first" the first request for each slider position. The last line
is one JSON object. Targets (issue 6): p95 <= 20 ms cached, start <= 3 s.
"""

from __future__ import annotations

import argparse
import http.client
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def start_server(run: Path) -> tuple[subprocess.Popen[str], str, float]:
    started = time.perf_counter()
    process = subprocess.Popen(
        [sys.executable, "-m", "cac_explain", "serve", str(run), "--port", "0"],
        stdout=subprocess.PIPE,
        text=True,
    )
    line = process.stdout.readline().strip()
    if not line.startswith("cac-explain serve: http://"):
        process.kill()
        raise SystemExit(f"serve did not start: {line!r}")
    address = line.split()[2].removeprefix("http://").rstrip("/")
    connection = http.client.HTTPConnection(address, timeout=10)
    connection.request("GET", "/api/runs")
    reply = connection.getresponse()
    reply.read()
    assert reply.status == 200, reply.status
    connection.close()
    return process, address, time.perf_counter() - started


def timed_get(connection: http.client.HTTPConnection, path: str) -> tuple[float, bytes]:
    started = time.perf_counter()
    connection.request("GET", path)
    reply = connection.getresponse()
    body = reply.read()
    elapsed = time.perf_counter() - started
    if reply.status != 200:
        raise SystemExit(f"GET {path}: {reply.status} {body[:200]!r}")
    return elapsed * 1000, body


def percentiles(samples: list[float]) -> dict[str, float]:
    ordered = sorted(samples)
    p95 = ordered[min(len(ordered) - 1, round(0.95 * (len(ordered) - 1)))]
    return {"p50_ms": round(statistics.median(ordered), 3), "p95_ms": round(p95, 3)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", nargs="?", type=Path, default=REPO / "checkpoints")
    parser.add_argument("--requests", type=int, default=300, help="requests per endpoint")
    args = parser.parse_args()

    process, address, start_seconds = start_server(args.run)
    try:
        connection = http.client.HTTPConnection(address, timeout=10)
        _, body = timed_get(connection, "/api/runs")
        run = json.loads(body)[0]
        base = f"/api/runs/{run['id']}"
        _, body = timed_get(connection, f"{base}/timeline")
        steps = json.loads(body)["steps"]
        if not steps:
            raise SystemExit(f"{run['name']} has no intervals to benchmark")

        first = [timed_get(connection, f"{base}/intervals/{step}")[0] for step in steps]
        timeline = [timed_get(connection, f"{base}/timeline")[0] for _ in range(args.requests)]
        intervals = [
            timed_get(connection, f"{base}/intervals/{steps[i % len(steps)]}")[0]
            for i in range(args.requests)
        ]
        connection.close()
    finally:
        process.terminate()
        process.wait(timeout=10)

    result = {
        "benchmark": "serve",
        "run": run["name"],
        "task_id": run["task_id"],
        "intervals": len(steps),
        "start_seconds": round(start_seconds, 3),
        "timeline_cached": percentiles(timeline),
        "interval_cached": percentiles(intervals),
        "interval_first": percentiles(first),
        "targets": {"p95_ms": 20, "start_seconds": 3},
        "meets_targets": max(percentiles(timeline)["p95_ms"], percentiles(intervals)["p95_ms"])
        <= 20
        and start_seconds <= 3,
    }
    print(
        f"start {result['start_seconds']} s; timeline p50/p95 "
        f"{result['timeline_cached']['p50_ms']}/{result['timeline_cached']['p95_ms']} ms; "
        f"interval p50/p95 {result['interval_cached']['p50_ms']}/"
        f"{result['interval_cached']['p95_ms']} ms"
    )
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
