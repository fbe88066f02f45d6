"""scripts/study_report.py on the shipped study: a row per seed with the counts the runs hold,
and the group's stages counted over the seeds shipped."""

import re
import subprocess
import sys
from pathlib import Path

from support.runs import SHIPPED_STUDY

from cac_explain import open_run

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "study_report.py"


def test_the_report_counts_what_each_shipped_run_holds():
    reply = subprocess.run(
        [sys.executable, str(SCRIPT), str(SHIPPED_STUDY)], capture_output=True, text=True
    )
    assert reply.returncode == 0, reply.stderr
    report = reply.stdout
    runs = [open_run(path) for path in sorted(SHIPPED_STUDY.glob("hammer-v3-*"))]
    seeds = len(runs) // 2
    assert f"## CAC: {seeds} seed" in report and f"## SAC: {seeds} seed" in report
    for run in runs:
        episodes = run.training_episodes()
        succeeded, ended = int(episodes["successes"].sum()), int(episodes["episodes"].sum())
        assert f"| {run.seed} | " in report and f"{succeeded:,} of {ended:,} (" in report
    group_stages = re.findall(r"in (\d+) of (\d+) seeds", report)
    assert group_stages and all(int(n) == seeds and int(k) <= seeds for k, n in group_stages)
