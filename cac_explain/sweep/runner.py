"""Running a sweep's trials as Ray tasks, each one the ordinary Trainer into its run directory.

The driver owns the retries (the tasks have Ray's own retries off): it knows each attempt's error,
can say so, and records a trial it gives up on in the sweep's status files. A retried trial, like
a trial of a re-run sweep, continues from its run's newest checkpoint (``Trainer.resume``).
"""

from __future__ import annotations

import json
import logging
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import ray

from cac_explain.runs import clear_trial_status, mark_trial_failed, read_sweep, write_sweep
from cac_explain.runs.sweep_manifest import SWEEP_FILE
from cac_explain.sweep.grid import TrialSpec

# Trials pass paths and small dicts only; Ray's minimum object store is plenty.
OBJECT_STORE_BYTES = 80 * 1024**2


class SweepMismatchError(ValueError):
    """DIR already holds a different sweep (other trials or settings)."""


@dataclass
class TrialOutcome:
    """What became of one trial in this invocation."""

    trial_id: str
    # skipped (finished before), finished, failed, busy (written by another process), interrupted
    state: str = "queued"
    attempts: int = 0
    # The step the successful attempt started at: 0 for a fresh run, else its checkpoint's step.
    start_step: int | None = None
    errors: list[str] = field(default_factory=list)


@dataclass
class SweepResult:
    path: Path
    outcomes: dict[str, TrialOutcome]
    wall_seconds: float

    @property
    def failed(self) -> list[TrialOutcome]:
        return [o for o in self.outcomes.values() if o.state in ("failed", "busy")]

    @property
    def interrupted(self) -> bool:
        return any(o.state == "interrupted" for o in self.outcomes.values())


def train_trial(sweep_dir: str, spec: TrialSpec, torch_threads: int) -> dict[str, Any]:
    """Train (or continue) one trial; runs inside a Ray worker."""
    import dataclasses

    import torch

    from cac_explain.runs.layout import RUN_FILE
    from cac_explain.training import Trainer

    # ray.cancel stops a running task by a simulated SIGINT, which does nothing where SIGINT is
    # ignored (workers of a driver started as a shell's background job inherit that): the
    # trainer then never gets the KeyboardInterrupt that makes it checkpoint its step.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    run_dir = Path(sweep_dir) / spec.run_dir
    config = spec.config()
    if (run_dir / RUN_FILE).exists():
        trainer = Trainer.resume(run_dir, total_steps=config.total_steps)
    else:
        # The threads this trial was given, also in run.json (it records what ran).
        config = dataclasses.replace(config, torch_threads=torch_threads)
        trainer = Trainer(config, run_dir)
    # A resumed run's config sets its threads from its first session; the sweep's count wins.
    torch.set_num_threads(torch_threads)
    start_step = trainer.step
    result = trainer.run()
    return {"start_step": start_step, "steps": result.steps, "interrupted": result.interrupted}


_remote_train_trial = ray.remote(max_retries=0)(train_trial)


def _write_manifest(
    out: Path, name: str, grid: dict[str, Any], trials: Sequence[TrialSpec]
) -> None:
    entries = json.loads(json.dumps([trial.manifest_entry() for trial in trials]))
    created = None
    if (out / SWEEP_FILE).exists():
        existing = read_sweep(out)  # SweepFormatError for a damaged manifest
        old_entries = json.loads((out / SWEEP_FILE).read_bytes())["trials"]
        differing = [entry["trial_id"] for entry in entries if entry not in old_entries]
        differing += [entry["trial_id"] for entry in old_entries if entry not in entries]
        if differing:
            shown = ", ".join(list(dict.fromkeys(differing))[:5])
            raise SweepMismatchError(
                f"{out} holds a different sweep (trials differ: {shown}); "
                "re-run its own command to resume it, or choose another --out"
            )
        created = existing.created
    write_sweep(out, name=name, grid=grid, trials=entries, created=created)


def connect(address: str | None) -> bool:
    """Start a local Ray instance (``address`` None) or join ``address``; True if this call
    connected (and so should shut down), False when Ray was already initialised."""
    if ray.is_initialized():
        return False
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    options: dict[str, Any] = {"log_to_driver": False, "logging_level": logging.WARNING}
    if address is None:
        options.update(
            num_cpus=os.cpu_count(),
            include_dashboard=False,
            object_store_memory=OBJECT_STORE_BYTES,
        )
    else:
        options["address"] = address
    ray.init(**options)
    return True


def _error_summary(error: BaseException) -> str:
    if isinstance(error, ray.exceptions.RayTaskError) and error.cause is not None:
        cause = error.cause
        return f"{type(cause).__name__}: {cause}"
    first_line = str(error).strip().splitlines()[0] if str(error).strip() else ""
    return f"{type(error).__name__}: {first_line}"


def _newest_train_step(run_dir: Path) -> int:
    """The step of the last complete train record, from the file's tail (runs grow long)."""
    path = run_dir / "train.jsonl"
    try:
        with path.open("rb") as file:
            file.seek(max(file.seek(0, os.SEEK_END) - 4096, 0))
            tail = file.read()
    except OSError:
        return 0
    for line in reversed(tail.split(b"\n")[1:-1] if b"\n" in tail else []):
        try:
            return int(json.loads(line)["step"])
        except (ValueError, KeyError, TypeError):
            continue
    return 0


class _Progress:
    """One plain line on each trial's end and at most every ``every`` seconds in between."""

    def __init__(self, out: Path, every: float, write: Callable[[str], None]) -> None:
        self.out, self.every, self.write = out, every, write
        self.start = time.monotonic()
        self.last = -float("inf")

    def report(self, queued: int, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self.last < self.every:
            return
        self.last = now
        sweep = read_sweep(self.out)
        counts = sweep.counts()
        done = sum(
            t.total_steps
            if t.status == "finished"
            else min(max(_newest_train_step(t.run_dir), t.checkpoint_step), t.total_steps)
            for t in sweep.trials
        )
        total = sum(t.total_steps for t in sweep.trials)
        elapsed = time.strftime("%H:%M:%S", time.gmtime(now - self.start))
        self.write(
            f"[sweep {elapsed}] {counts['finished']}/{len(sweep.trials)} finished, "
            f"{counts['running']} running, {max(queued - counts['running'], 0)} queued, "
            f"{counts['failed']} failed | steps {done:,}/{total:,} ({100 * done / total:.0f}%)"
        )


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def run_sweep(
    out: str | os.PathLike[str],
    trials: Sequence[TrialSpec],
    *,
    grid: dict[str, Any],
    name: str | None = None,
    address: str | None = None,
    max_retries: int = 2,
    cpus_per_trial: float = 1.0,
    progress_every: float = 30.0,
    write: Callable[[str], None] = _stderr,
) -> SweepResult:
    """Run every unfinished trial of the sweep in ``out``, retrying each up to ``max_retries``
    times; finished trials are skipped, stopped or failed ones resumed from their checkpoints."""
    if max_retries < 0:
        raise ValueError(f"max_retries must not be negative, got {max_retries}")
    if cpus_per_trial <= 0:
        raise ValueError(f"cpus_per_trial must be positive, got {cpus_per_trial}")
    started = time.monotonic()
    out = Path(out).absolute()
    _write_manifest(out, name or out.name, grid, trials)
    outcomes = {trial.trial_id: TrialOutcome(trial.trial_id) for trial in trials}
    todo = []
    for spec, trial in zip(trials, read_sweep(out).trials, strict=True):
        if trial.status == "finished":
            outcomes[spec.trial_id].state = "skipped"
        elif trial.status == "running":
            outcomes[spec.trial_id].state = "busy"
            outcomes[spec.trial_id].errors.append("its run is being written by another process")
        else:
            todo.append(spec)
    skipped = sum(o.state == "skipped" for o in outcomes.values())
    write(f"sweep {out}: {len(trials)} trials, {skipped} finished before, {len(todo)} to run")
    if todo:
        owns_ray = connect(address)
        try:
            with _signals_interrupt():
                _run_trials(out, todo, outcomes, max_retries, cpus_per_trial, progress_every, write)
        finally:
            if owns_ray:
                ray.shutdown()
    return SweepResult(out, outcomes, time.monotonic() - started)


@contextmanager
def _signals_interrupt() -> Iterator[None]:
    """SIGTERM and SIGINT raise KeyboardInterrupt in the driver while trials run, so a batch
    system's stop or a Ctrl-C cancels the trials and each trainer checkpoints its step.

    Installed after ``ray.init``, which sets a SIGTERM handler of its own that just exits; SIGINT
    is set too because a driver started as a shell's background job inherits it ignored."""
    if threading.current_thread() is not threading.main_thread():
        yield  # only the main thread may set handlers; a caller's thread keeps the caller's
        return

    def interrupt(signum: int, frame: object) -> None:
        raise KeyboardInterrupt(signal.Signals(signum).name)

    previous = {sig: signal.signal(sig, interrupt) for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _run_trials(
    out: Path,
    todo: Sequence[TrialSpec],
    outcomes: dict[str, TrialOutcome],
    max_retries: int,
    cpus_per_trial: float,
    progress_every: float,
    write: Callable[[str], None],
) -> None:
    threads = max(1, int(cpus_per_trial))

    def submit(spec: TrialSpec) -> ray.ObjectRef:
        clear_trial_status(out, spec.trial_id)
        outcomes[spec.trial_id].attempts += 1
        task = _remote_train_trial.options(num_cpus=cpus_per_trial, name=spec.trial_id)
        return task.remote(str(out), spec, threads)

    pending = {submit(spec): spec for spec in todo}
    progress = _Progress(out, progress_every, write)
    progress.report(len(pending), force=True)
    try:
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=min(progress_every, 5.0))
            for ref in ready:
                spec = pending.pop(ref)
                outcome = outcomes[spec.trial_id]
                try:
                    info = ray.get(ref)
                except ray.exceptions.RayError as error:
                    outcome.errors.append(_error_summary(error))
                    tries = f"attempt {outcome.attempts} of {max_retries + 1}"
                    if outcome.attempts <= max_retries:
                        write(f"{spec.trial_id} failed ({tries}): {outcome.errors[-1]}; retrying")
                        pending[submit(spec)] = spec
                    else:
                        outcome.state = "failed"
                        mark_trial_failed(
                            out, spec.trial_id, outcome.errors[-1], attempts=outcome.attempts
                        )
                        write(f"{spec.trial_id} failed ({tries}): {outcome.errors[-1]}")
                else:
                    outcome.start_step = info["start_step"]
                    outcome.state = "interrupted" if info["interrupted"] else "finished"
                progress.report(len(pending), force=True)
            progress.report(len(pending))
    except KeyboardInterrupt:
        # Ray raises KeyboardInterrupt in the tasks: each trainer checkpoints its step and exits.
        write("interrupted: stopping the trials at a checkpoint; re-run the same command to resume")
        for ref in pending:
            ray.cancel(ref)
        ray.wait(list(pending), num_returns=len(pending), timeout=60)
        for spec in pending.values():
            outcomes[spec.trial_id].state = "interrupted"
