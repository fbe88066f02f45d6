"""kill -9 the trainer 20 times, each time inside a phase picked in turn (an update, a causal step,
an evaluation, a checkpoint write) at a random moment of it, and resume after each kill.

After every kill the run must read with every stream's steps strictly increasing, gapless and
unique: by ``open_run``, by a fresh `cac-explain serve`, and by one that has served it since the
first kill (and so has seen every resume truncate the streams). ``--resume`` must keep everything
up to the newest complete resume state byte for byte (records and policy files) and carry on from
there. The last resume runs to the end with the real `cac-explain train`, without the launcher's
announcements. Slow: every session and every fresh server starts a Python with torch.
"""

from __future__ import annotations

import hashlib
import json
import os
import random
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hardening_support import wait_for
from support.server import Server

from cac_explain import open_run
from cac_explain.runs.layout import resume_markers

pytestmark = pytest.mark.slow

LAUNCHER = Path(__file__).with_name("crash_launcher.py")
PHASES = ("update", "causal", "evaluation", "checkpoint")
KILLS = 20
INTERVAL, EVAL_EVERY, LOG_EVERY, CHECKPOINT_EVERY = 100, 100, 100, 200
EVERY = {"timeline": INTERVAL, "eval": EVAL_EVERY, "train": LOG_EVERY}
# Which occurrence in a session is killed (0 is skipped: its duration sets the random delay of
# the next one). Updates run every step, the others every 100 or 200 steps.
OCCURRENCES = {"update": (1, 500), "causal": (1, 4), "evaluation": (1, 4), "checkpoint": (1, 3)}
SESSION_TIMEOUT = 180.0


def train_args(run_dir: Path, steps: int, *extra: str) -> list[str]:
    return [
        "train", "gym/Pendulum-v1", "--run", str(run_dir), "--steps", str(steps),
        "--learning-starts", "100", "--random-steps", "100", "--causal-interval", str(INTERVAL),
        "--causal-samples", "100",
        "--eval-every", str(EVAL_EVERY), "--eval-episodes", "1",
        "--checkpoint-every", str(CHECKPOINT_EVERY), "--train-log-every", str(LOG_EVERY),
        "--hidden", "32,32", "--batch-size", "32", "--no-progress", *extra,
    ]  # fmt: skip


def kill_inside(
    run_dir: Path, phase: str, occurrence: int, rng: random.Random, log: Path, resume: bool
) -> set[str]:
    """Train (or resume) under the launcher and SIGKILL it ``occurrence`` times into ``phase``,
    a random share of that phase's last duration after it began; returns the phases that were
    open when it died."""
    read_end, write_end = os.pipe()
    with log.open("w") as stderr:
        process = subprocess.Popen(
            [sys.executable, str(LAUNCHER), str(write_end),
             *train_args(run_dir, 1_000_000, *(["--resume"] if resume else []))],
            pass_fds=(write_end,), stdout=subprocess.DEVNULL, stderr=stderr,
        )  # fmt: skip
    os.close(write_end)
    seen: Counter[str] = Counter()
    began: dict[str, float] = {}
    lasted: dict[str, float] = {}
    open_phases: set[str] = set()
    killed = False
    deadline = time.monotonic() + SESSION_TIMEOUT
    try:
        with os.fdopen(read_end, "rb") as events:
            for line in events:  # to the end: what the process announced before it died
                kind, name = line.decode().split()
                now = time.perf_counter()
                if kind == "end":
                    open_phases.discard(name)
                    lasted[name] = now - began[name]
                    continue
                open_phases.add(name)
                began[name] = now
                if not killed and name == phase and seen[name] == occurrence:
                    time.sleep(rng.uniform(0.0, lasted[name]))
                    process.kill()
                    killed = True
                seen[name] += 1
                if time.monotonic() > deadline:
                    break
    finally:
        process.kill()
        process.wait()
    assert killed, f"{phase} #{occurrence} never came: {log.read_text()[-2000:]}"
    return open_phases


def newest_resume_step(run_dir: Path) -> int | None:
    """The step of the newest complete resume state: its marker is written last, atomically."""
    markers = resume_markers(run_dir)
    return markers[-1][0] if markers else None


def policy_digests(run_dir: Path, up_to: int) -> dict[int, str]:
    return {
        step: hashlib.sha256(path.read_bytes()).hexdigest()
        for step, path in open_run(run_dir).checkpoints
        if step <= up_to
    }


def check_readable(run_dir: Path) -> dict[str, list[dict[str, Any]]]:
    """The run as open_run and the server's app read it after a kill; returns its records."""
    run = open_run(run_dir)
    assert not run.warnings, run.warnings
    records = {stream: run.records(stream) for stream in EVERY}
    for stream, every in EVERY.items():
        steps = [record["step"] for record in records[stream]]
        assert steps == list(range(every, every * len(steps) + 1, every)), (stream, steps)
    policies = [step for step, _ in run.checkpoints]
    assert policies == list(
        range(CHECKPOINT_EVERY, CHECKPOINT_EVERY * len(policies) + 1, CHECKPOINT_EVERY)
    )
    for step in policies:
        run.load_policy_tensors(step)

    return records


def check_served(server: Server, timeline_steps: list[int], *, fresh: bool) -> None:
    """Every endpoint the page reads answers; the timeline is the one on disk (a server that was
    running catches up within a poll or two, and never shows a duplicate or a gap meanwhile)."""
    (summary,) = server.get("/api/runs").json()
    base = f"/api/runs/{summary['id']}"

    def current() -> bool:
        served = server.get(base + "/timeline").json()["steps"]
        assert served == list(range(INTERVAL, INTERVAL * len(served) + 1, INTERVAL)), served
        return served == timeline_steps

    if fresh:
        assert current()
    else:
        wait_for(current, 30.0, f"the running server never showed {timeline_steps[-3:]}")
    for suffix in ("", "/metrics", "/checkpoints", "/stages"):
        reply = server.get(base + suffix)
        assert reply.status == 200, (suffix, reply.body[:300])
    if timeline_steps:
        assert server.get(f"{base}/intervals/{timeline_steps[-1]}").status == 200


def kept_up_to(records: dict[str, list[dict[str, Any]]], step: int) -> dict[str, list[dict]]:
    return {stream: [r for r in rows if r["step"] <= step] for stream, rows in records.items()}


def test_kill_9_at_twenty_moments_loses_nothing_before_the_last_checkpoint(tmp_path, start_server):
    run_dir = tmp_path / "run"
    rng = random.Random(20)
    # (newest complete resume step, the records and policy files up to it) after each kill
    promises: list[tuple[int, dict[str, list[dict]], dict[int, str]]] = []
    hits: Counter[str] = Counter()
    running = None  # a server started after the first kill, kept through every resume
    for kill in range(KILLS):
        phase = PHASES[kill % len(PHASES)]
        occurrence = rng.randint(*OCCURRENCES[phase])
        log = tmp_path / f"session-{kill}.log"
        open_phases = kill_inside(run_dir, phase, occurrence, rng, log, resume=kill > 0)
        hits[phase] += phase in open_phases

        records = check_readable(run_dir)
        steps = [record["step"] for record in records["timeline"]]
        with Server(run_dir) as fresh:
            check_served(fresh, steps, fresh=True)
        running = running or start_server(run_dir)
        check_served(running, steps, fresh=False)
        for step, kept, digests in promises:
            assert kept_up_to(records, step) == kept, f"kill {kill} lost records up to {step}"
            assert policy_digests(run_dir, step) == digests, f"kill {kill} lost policies"
        step = newest_resume_step(run_dir)
        if step is not None:
            assert not promises or step >= promises[-1][0]
            promises.append((step, kept_up_to(records, step), policy_digests(run_dir, step)))

    assert promises, "no session reached a checkpoint"
    total = promises[-1][0] + 2 * CHECKPOINT_EVERY
    finished = subprocess.run(
        [sys.executable, "-m", "cac_explain", *train_args(run_dir, total, "--resume")],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert finished.returncode == 0, finished.stderr[-3000:]
    assert json.loads(finished.stdout.strip().splitlines()[-1])["steps"] == total
    records = check_readable(run_dir)
    for stream, every in EVERY.items():
        assert [r["step"] for r in records[stream]] == list(range(every, total + 1, every))
    assert [s for s, _ in open_run(run_dir).checkpoints] == list(
        range(CHECKPOINT_EVERY, total + 1, CHECKPOINT_EVERY)
    )
    check_served(running, [r["step"] for r in records["timeline"]], fresh=False)
    for step, kept, digests in promises:
        assert kept_up_to(records, step) == kept
        assert policy_digests(run_dir, step) == digests
    # Training time adds up across the 21 sessions: it never restarts from a killed session's.
    wall = np.array([record["wall_seconds"] for record in records["train"]])
    assert np.all(np.diff(wall) > 0)
    print(f"kills inside their phase: {dict(hits)} of {KILLS // len(PHASES)} each")
    # The kills are meant to land inside their phase; a few land just after it ends.
    assert all(hits[phase] >= 2 for phase in PHASES), hits
