"""Two `cac-explain serve` processes read one run while a real trainer writes it: every reply is
a 200 that parses, step lists only ever grow and stay strictly increasing, columns stay aligned.
"""

from __future__ import annotations

import itertools
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest
from hardening_support import wait_for
from support.server import Server

# A short real CAC run (2000 steps): intervals every 100 steps, a checkpoint and an evaluation
# every 200, so every stream and the checkpoint folder change while the servers read them.
TRAINER = textwrap.dedent(
    """
    import sys
    from pathlib import Path
    from cac_explain.training import Trainer, preset_config

    config = preset_config(
        "paper", task_id="gym/Pendulum-v1", algo="cac", total_steps=2000, learning_starts=100,
        random_steps=100,
        causal_interval=100, causal_samples=100, eval_every=200, eval_episodes=1,
        checkpoint_every=200, train_log_every=50,
        agent={"hidden_sizes": [32, 32], "batch_size": 32},
    )
    Trainer(config, Path(sys.argv[1])).run()
    """
)


def _strictly_increasing(steps: list[int]) -> bool:
    return all(a < b for a, b in itertools.pairwise(steps))


class Reader(threading.Thread):
    """Polls one server's endpoints until told to stop; records every inconsistency it sees."""

    def __init__(self, server: Server, run_id: str) -> None:
        super().__init__(daemon=True)
        self.server, self.run_url = server, f"/api/runs/{run_id}"
        self.stop_event = threading.Event()
        self.problems: list[str] = []
        self.requests = 0
        self.timeline_lengths: set[int] = set()

    def run(self) -> None:
        seen = {"timeline": 0, "metrics": 0, "checkpoints": 0}
        while not self.stop_event.is_set():
            try:
                self._poll(seen)
            except Exception as error:  # any failure to parse is a partial read
                self.problems.append(f"{type(error).__name__}: {error}")

    def _poll(self, seen: dict[str, int]) -> None:
        timeline = self._get("/timeline")
        steps = timeline["steps"]
        if not _strictly_increasing(steps) or len(steps) < seen["timeline"]:
            self.problems.append(f"timeline steps {steps} after {seen['timeline']} of them")
        if any(len(column) != len(steps) for column in timeline["weights"].values()):
            self.problems.append("timeline columns of different lengths")
        seen["timeline"] = len(steps)
        self.timeline_lengths.add(len(steps))
        if steps:
            view = self._get(f"/intervals/{steps[-1]}")
            if view["step"] != steps[-1]:
                self.problems.append(f"interval {steps[-1]} answered as {view['step']}")
        metrics = self._get("/metrics")
        if not _strictly_increasing(metrics["steps"]) or len(metrics["steps"]) < seen["metrics"]:
            self.problems.append(f"metrics steps {metrics['steps']}")
        seen["metrics"] = len(metrics["steps"])
        checkpoints = [c["step"] for c in self._get("/checkpoints")]
        if not _strictly_increasing(checkpoints) or len(checkpoints) < seen["checkpoints"]:
            self.problems.append(f"checkpoint steps {checkpoints}")
        seen["checkpoints"] = len(checkpoints)
        summary = self._get("")
        if summary["error"] is not None:
            self.problems.append(f"run error: {summary['error']}")

    def _get(self, suffix: str):
        reply = self.server.get(self.run_url + suffix)
        self.requests += 1
        if reply.status != 200:
            raise AssertionError(f"{suffix}: {reply.status} {reply.body[:200]!r}")
        return reply.json()


@pytest.mark.slow  # over 10 s; `make test-slow` (and CI) runs it
def test_two_servers_read_a_run_while_the_trainer_writes_it(tmp_path: Path, start_server) -> None:
    # The servers watch the folder first, so they are up before the (fast) trainer writes.
    folder = tmp_path / "runs"
    folder.mkdir()
    servers = [start_server(folder), start_server(folder)]
    trainer = subprocess.Popen([sys.executable, "-c", TRAINER, str(folder / "live")])
    try:

        def found_by_both() -> bool:
            return all(
                any(run["name"] == "live" for run in server.get("/api/runs").json())
                for server in servers
            )

        wait_for(found_by_both, 60, "the servers never found the trainer's run")
        run_ids = [server.get("/api/runs").json()[0]["id"] for server in servers]
        readers = [Reader(server, run_id) for server, run_id in zip(servers, run_ids, strict=True)]
        for reader in readers:
            reader.start()
        assert trainer.wait(timeout=240) == 0
        time.sleep(1.5)  # a few more polls, so the servers take in the last records
    finally:
        if trainer.poll() is None:
            trainer.kill()
            trainer.wait()
    for reader in readers:
        reader.stop_event.set()
        reader.join(timeout=20)

    for reader in readers:
        assert reader.problems == [], reader.problems[:5]
        assert reader.requests > 50
        # It read the run mid-training, not only before and after.
        assert len(reader.timeline_lengths - {0, 20}) >= 1, reader.timeline_lengths
    final = [
        server.get(f"/api/runs/{run_id}/timeline").json()["steps"]
        for server, run_id in zip(servers, run_ids, strict=True)
    ]
    assert final[0] == final[1] == list(range(100, 2001, 100))
