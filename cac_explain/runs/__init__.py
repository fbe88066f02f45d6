"""The on-disk run format (see docs/run-format.md): the trainer writes, everything else reads.

Sweep manifests (``sweep.json``, docs/sweep.md) live here too: ``read_sweep`` and ``find_sweeps``.

``RunWriter`` appends records and saves safetensors checkpoints crash-safely; ``open_run`` reads a
run, also while it grows; nothing here imports the trainer.
"""

from cac_explain.runs.errors import (
    CorruptCheckpointError,
    CorruptRunError,
    IncompleteRunError,
    InvalidRecordError,
    NoCheckpointError,
    RunExistsError,
    RunLockedError,
    RunStoreError,
    StepOrderError,
)
from cac_explain.runs.layout import FORMAT_VERSION, STREAMS
from cac_explain.runs.reader import Run, find_runs, open_run, open_runs
from cac_explain.runs.records import CorruptLine
from cac_explain.runs.run_info import package_versions
from cac_explain.runs.sweep_manifest import (
    TRIAL_STATES,
    Sweep,
    SweepFormatError,
    SweepTrial,
    clear_trial_status,
    find_sweeps,
    mark_trial_failed,
    read_sweep,
    write_sweep,
)


def __getattr__(name: str):
    # The writer needs torch (safetensors of tensors); readers (the server, exporters) do not, so
    # it is imported on first use only.
    if name in ("ResumeState", "RunWriter"):
        from cac_explain.runs import writer

        return getattr(writer, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "FORMAT_VERSION",
    "STREAMS",
    "TRIAL_STATES",
    "CorruptCheckpointError",
    "CorruptLine",
    "CorruptRunError",
    "IncompleteRunError",
    "InvalidRecordError",
    "NoCheckpointError",
    "ResumeState",
    "Run",
    "RunExistsError",
    "RunLockedError",
    "RunStoreError",
    "RunWriter",
    "StepOrderError",
    "Sweep",
    "SweepFormatError",
    "SweepTrial",
    "clear_trial_status",
    "find_runs",
    "find_sweeps",
    "mark_trial_failed",
    "open_run",
    "open_runs",
    "package_versions",
    "read_sweep",
    "write_sweep",
]
