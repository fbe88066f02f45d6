"""A reader polling a run that another process is appending to never sees half a record."""

import subprocess
import sys
import textwrap
import time

from cac_explain.runs import open_run

N_RECORDS = 3000
N_OBSERVATIONS = 39

WRITER = textwrap.dedent(
    """
    import sys, time
    from pathlib import Path
    from cac_explain.runs import RunWriter

    run_dir, n_records, n_observations = Path(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
    writer = RunWriter.create(
        run_dir, task_id="t", algo="cac", config={}, seed=0,
        action_names=["a0", "a1", "a2", "a3"],
        observation_names=[f"o{i}" for i in range(n_observations)],
    )
    while not (run_dir / "reader-ready").exists():
        time.sleep(0.01)
    for step in range(n_records):
        writer.append_timeline({
            "step": step,
            "weights": [1.0, 1.0, 1.0, 1.0],
            "observation_coefficients": [step / 7.0] * n_observations,
            # lines longer than a page, so one append spans several page-cache copies
            "padding": "x" * (2000 + 3000 * (step % 3)),
        })
        if step % 200 == 0:
            time.sleep(0.002)
    writer.close()
    """
)


def test_a_reader_in_another_process_only_sees_whole_records(tmp_path):
    run_dir = tmp_path / "run"
    writer = subprocess.Popen(
        [sys.executable, "-c", WRITER, str(run_dir), str(N_RECORDS), str(N_OBSERVATIONS)]
    )
    try:
        deadline = time.monotonic() + 30
        while not (run_dir / "run.json").exists():
            assert writer.poll() is None and time.monotonic() < deadline
            time.sleep(0.01)
        run = open_run(run_dir, strict=True)  # strict: a torn record would raise
        (run_dir / "reader-ready").touch()
        partial_counts = set()
        while writer.poll() is None:
            assert time.monotonic() < deadline
            time.sleep(0.005)  # poll like a server would, leaving the CPU to the writer
            run.refresh()
            records = run.records("timeline")
            if 0 < len(records) < N_RECORDS:
                partial_counts.add(len(records))
            last = records[-1] if records else None
            if last is not None:
                assert last["step"] == len(records) - 1
                assert last["padding"] == "x" * (2000 + 3000 * (last["step"] % 3))
                assert len(last["observation_coefficients"]) == N_OBSERVATIONS
        assert writer.wait() == 0
    finally:
        writer.kill()
    run.refresh()
    assert [r["step"] for r in run.records("timeline")] == list(range(N_RECORDS))
    assert run.warnings == [] and len(partial_counts) >= 1
