"""The runs a server shows: opened once, refreshed incrementally, and told to subscribers.

A ``ServedRun`` holds a run's reader, its current ``Snapshot`` and the responses serialised from
it (cached per snapshot version; a new version drops them). The ``RunRegistry`` finds the runs
in the paths given to ``serve``, polls them, and publishes what grew as server-sent events.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import re
import threading
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cac_explain.runs import Run, RunStoreError, find_runs, open_run
from cac_explain.runs.layout import held_flock_inodes, is_run, writer_lock_held
from cac_explain.server.models import RunDetail, RunEvent, RunSummary
from cac_explain.server.snapshot import Snapshot

if TYPE_CHECKING:
    from cac_explain.explain.groups import GroupMembers, SeedSeries
    from cac_explain.explain.stage_checks import StageCheckRun

log = logging.getLogger(__name__)

# Enough for every endpoint of a few hundred slider positions; beyond it the cache starts over.
_MAX_CACHED_RESPONSES = 2048
# A slow SSE client must not make the server hold an ever-growing backlog for it.
_MAX_QUEUED_EVENTS = 256


class ServedRun:
    """One served run: its reader, the current snapshot and the responses built from it."""

    def __init__(self, run_id: str, path: Path) -> None:
        self.id = run_id
        self.path = path
        self.error: str | None = None
        self._refresh_lock = threading.Lock()
        self._run: Run = open_run(path)
        self._version = 0
        self.snapshot = Snapshot.of(self._run, self._version)
        self._responses: dict[tuple[Any, ...], tuple[int, bytes]] = {}

    @property
    def run(self) -> Run:
        return self._run

    def seed_series(self) -> SeedSeries:
        """The group analysis's view of this run, from its current snapshot."""
        from cac_explain.explain.groups import (
            PROGRESS_METRICS,
            TRAINING_SUCCESS,
            SeedSeries,
            posthoc_rates,
        )
        from cac_explain.runs.episodes import success_between

        snapshot = self.snapshot
        evaluations = snapshot.eval_records
        return SeedSeries(
            run_id=self.id,
            seed=self._run.seed,
            steps=snapshot.steps,
            weights=snapshot.weights,
            stage_starts=tuple(stage.start_step for stage in snapshot.stages[1:]),
            weight_sd=snapshot.weight_sd,
            causal_interval=self._run.causal_interval,
            eval_steps=snapshot.eval_steps,
            eval_values={
                **{
                    metric: np.asarray(
                        [np.nan if r.get(metric) is None else r[metric] for r in evaluations],
                        float,
                    )
                    for metric in PROGRESS_METRICS
                },
                TRAINING_SUCCESS: success_between(snapshot.training_episodes, snapshot.eval_steps),
            },
            # Read at each call, as `/posthoc` is: written beside a run that may not change.
            posthoc=posthoc_rates(self._run),
        )

    def stage_check_run(self) -> StageCheckRun:
        """The stage checks' view of this run, from its current snapshot."""
        from cac_explain.explain.stage_checks import StageCheckRun

        snapshot = self.snapshot
        return StageCheckRun(
            run_id=self.id,
            seed=self._run.seed,
            path=Path(self.path),
            checkpoint_steps=tuple(int(step) for step in snapshot.checkpoint_steps),
            timeline_steps=tuple(int(step) for step in snapshot.steps),
        )

    def refresh(self) -> bool:
        """Take in what the trainer appended; True if the snapshot changed."""
        with self._refresh_lock:
            try:
                changed = self._run.refresh()
            except (OSError, RunStoreError, ValueError) as error:
                # The old snapshot stays served; the summary says what went wrong.
                message = f"{type(error).__name__}: {error}"
                changed, self.error = message != self.error, message
                return changed
            self.error = None
            if changed:
                self._version += 1
                self.snapshot = Snapshot.of(self._run, self._version)
            return changed

    def cached(
        self,
        key: tuple[Any, ...],
        build: Callable[[Snapshot], bytes],
        snapshot: Snapshot | None = None,
    ) -> tuple[int, bytes]:
        """``build(snapshot)`` once per snapshot version and key; returns (version, bytes).

        Pass the snapshot a caller already validated its arguments against (a refresh may swap
        in a newer one meanwhile); by default the current one.
        """
        snapshot = snapshot or self.snapshot
        hit = self._responses.get(key)
        if hit is not None and hit[0] == snapshot.version:
            return hit
        if len(self._responses) >= _MAX_CACHED_RESPONSES:
            self._responses.clear()
        built = (snapshot.version, build(snapshot))
        self._responses[key] = built
        return built

    def summary(self, held_locks: set[tuple[int, int, int]] | None = None) -> RunSummary:
        """`held_locks`: `held_flock_inodes()` read once for a list of runs (default: read
        here)."""
        snapshot, run = self.snapshot, self._run
        held = held_flock_inodes() if held_locks is None else held_locks
        return RunSummary(
            id=self.id,
            name=self.path.name,
            task_id=run.task_id,
            algo=run.algo,
            seed=run.seed,
            action_names=run.action_names,
            total_steps=run.total_steps,
            last_step=snapshot.last_step,
            intervals=len(snapshot.steps),
            evaluations=len(snapshot.eval_steps),
            checkpoints=len(snapshot.checkpoint_steps),
            version=snapshot.version,
            training=writer_lock_held(self.path, held),
            provenance=run.provenance,
            error=self.error,
        )

    def detail(self) -> RunDetail:
        run = self._run
        return RunDetail(
            **self.summary().model_dump(),
            observation_names=run.observation_names,
            reward_component_names=self.snapshot.reward_component_names(),
            config=run.config,
            created=run.created,
            warnings=[f"{w.file}:{w.line}: {w.reason}" for w in run.warnings],
        )


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "-", text).strip("-.") or "run"


class RunRegistry:
    """The runs found in the paths given to ``serve``; new runs in a given folder join later."""

    def __init__(self, sources: Iterable[str | Path], *, poll_interval: float = 0.5) -> None:
        self.sources = [Path(source).resolve() for source in sources]
        self.poll_interval = poll_interval
        self.entries: dict[str, ServedRun] = {}
        # (the ids of the runs with intervals, their groups): see `groups`
        self._groups_cache: tuple[tuple[str, ...], list[GroupMembers]] | None = None
        self._subscribers: set[asyncio.Queue[RunEvent]] = set()
        self._poll_task: asyncio.Task[None] | None = None
        self.closed = asyncio.Event()
        self.discover()

    def discover(self) -> bool:
        """Open runs not seen before; True if any joined. Unreadable runs are skipped."""
        known = {entry.path for entry in self.entries.values()}
        joined = False
        for path in self._run_paths():
            if path in known:
                continue
            try:
                entry = ServedRun(self._new_id(path), path)
            except (OSError, RunStoreError, ValueError) as error:
                log.warning("skipping %s: %s", path, error)
                continue
            self.entries[entry.id] = entry
            known.add(path)
            joined = True
        return joined

    def _run_paths(self) -> list[Path]:
        paths: list[Path] = []
        for source in self.sources:
            if is_run(source):
                paths.append(source)
            elif source.is_dir():
                paths.extend(path.resolve() for path in find_runs(source))
        return paths

    def _new_id(self, path: Path) -> str:
        candidates = [_slug(path.name), _slug(f"{path.parent.name}-{path.name}")]
        for candidate in candidates:
            if candidate not in self.entries:
                return candidate
        number = 2
        while f"{candidates[0]}-{number}" in self.entries:
            number += 1
        return f"{candidates[0]}-{number}"

    def get(self, run_id: str) -> ServedRun | None:
        return self.entries.get(run_id)

    def groups(self) -> list[tuple[GroupMembers, list[ServedRun]]]:
        """The groups of two or more runs with causal intervals (`explain.groups.group_members`),
        each with its runs ordered by seed. Membership changes only when a run joins or records
        its first interval, so it is computed once per such change."""
        from cac_explain.explain.groups import MIN_GROUP_RUNS, group_members

        entries = [e for e in list(self.entries.values()) if len(e.snapshot.steps)]
        key = tuple(entry.id for entry in entries)
        if self._groups_cache is None or self._groups_cache[0] != key:
            found = group_members([e.run for e in entries], list(key), min_runs=MIN_GROUP_RUNS)
            self._groups_cache = (key, found)
        by_id = {entry.id: entry for entry in entries}
        return [
            (members, [by_id[key[i]] for i in members.members]) for members in self._groups_cache[1]
        ]

    # Live updates: a polling task refreshes every run and tells the subscribers.

    def subscribe(self) -> asyncio.Queue[RunEvent]:
        queue: asyncio.Queue[RunEvent] = asyncio.Queue(maxsize=_MAX_QUEUED_EVENTS)
        self._subscribers.add(queue)
        return queue

    def unsubscribe(self, queue: asyncio.Queue[RunEvent]) -> None:
        self._subscribers.discard(queue)

    def _publish(self, event: RunEvent) -> None:
        for queue in self._subscribers:
            if queue.full():  # the client is not reading; it reloads on its next 'runs' anyway
                queue.get_nowait()
            queue.put_nowait(event)

    def poll_once(self) -> list[RunEvent]:
        """Refresh every run and look for new ones (blocking file reads: call it in a thread)."""
        events = [RunEvent(kind="runs")] if self.discover() else []
        for entry in list(self.entries.values()):
            if entry.refresh():
                events.append(RunEvent(kind="run", run=entry.summary()))
        return events

    async def _poll_forever(self) -> None:
        while True:
            await asyncio.sleep(self.poll_interval)
            try:
                events = await asyncio.to_thread(self.poll_once)
            except Exception:  # one bad poll must not end live updates for every run
                log.exception("polling the runs failed")
                continue
            for event in events:
                self._publish(event)

    def start(self) -> None:
        self._poll_task = asyncio.create_task(self._poll_forever())

    async def stop(self) -> None:
        self.closed.set()
        if self._poll_task is not None:
            self._poll_task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._poll_task
