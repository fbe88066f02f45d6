"""A huge run (10k causal intervals, 200 policy checkpoints) is served with bounded latency.

Slow: writing the run takes most of the time. The server's start includes stage detection over
the 10k intervals, which took about 30 s and 5 GB while its change-point search was exhaustive.
"""

from __future__ import annotations

import time
from collections.abc import Iterator

import pytest
from hardening_support import write_huge_run
from support.server import Server

INTERVALS, CHECKPOINTS = 10_000, 200
LATENCY_LIMIT_S = 1.0

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def huge_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Server, float]]:
    run = write_huge_run(
        tmp_path_factory.mktemp("huge") / "huge", intervals=INTERVALS, checkpoints=CHECKPOINTS
    )
    started = time.perf_counter()
    with Server(run) as server:
        yield server, time.perf_counter() - started


def _timed_get(server: Server, target: str) -> tuple[float, object]:
    started = time.perf_counter()
    reply = server.get(target)
    elapsed = time.perf_counter() - started
    assert reply.status == 200, (target, reply.body[:300])
    return elapsed, reply.json()


def test_every_endpoint_of_a_huge_run_answers_within_a_second(huge_server):
    server, _ = huge_server
    (summary,) = server.get("/api/runs").json()
    assert (summary["intervals"], summary["checkpoints"]) == (INTERVALS, CHECKPOINTS)
    run = f"/api/runs/{summary['id']}"
    # The first request builds the cached response, the second is served from the cache: both
    # count, since the first is what a page that just opened waits for.
    for suffix in ("/timeline", "/metrics", "/checkpoints", "/stages", ""):
        for attempt in ("cold", "cached"):
            elapsed, _ = _timed_get(server, run + suffix)
            assert elapsed < LATENCY_LIMIT_S, (suffix, attempt, elapsed)
    _, timeline = _timed_get(server, run + "/timeline")
    assert len(timeline["steps"]) == INTERVALS
    for step in (100, 500_000, INTERVALS * 100):  # first, middle, last slider positions
        elapsed, view = _timed_get(server, f"{run}/intervals/{step}")
        assert elapsed < LATENCY_LIMIT_S and view["step"] == step


def test_a_huge_run_is_served_within_ten_seconds_of_starting(huge_server):
    _, start_seconds = huge_server
    assert start_seconds < 10.0
