"""scripts/study_report.py on the shipped study: a row per seed with the counts the runs hold,
and the group's stages counted over the seeds shipped."""

import re
import shutil
import subprocess
import sys
from pathlib import Path

from support.runs import SHIPPED_STUDY, shipped_run

from cac_explain import open_run
from cac_explain.explain.stages import detect_stages, format_step

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "study_report.py"
_ROLLOUTS = shutil.ignore_patterns("rollouts")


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
    # Each seed beside ACE's figure: its first stage change and its extreme weights, as its own
    # stages and timeline hold them.
    for run in runs:
        stages = detect_stages(run)
        weights = run.timeline[[f"weights[{name}]" for name in run.action_names]].to_numpy()
        first = format_step(stages[1].start_step) if len(stages) > 1 else "none"
        row = f"| {run.seed} | {first} | {weights[:, -1].max():.2f} | {weights[:, :-1].min():.2f} |"
        assert row in report, row
    # The post hoc evaluations of the final window, as k of n episodes.
    for run in runs:
        window = run.posthoc_evaluations.query("step > 0.9 * @run.total_steps")
        for protocol, episodes in window.groupby("protocol"):
            k = int(episodes["success"].astype(bool).sum())
            assert f"{k} of {len(episodes)} (" in report, (run.path.name, protocol)
    group_stages = re.findall(r"in (\d+) of (\d+) seeds", report)
    assert group_stages and all(int(n) == seeds and int(k) <= seeds for k, n in group_stages)


def test_a_study_read_while_a_seed_trains_names_it_and_leaves_its_unreached_cells_empty(tmp_path):
    """A seed pair cut at 150k of its 500k steps, as a study read mid-run holds it: the report
    says which seed is short and how far it got, and the windows it has not reached read "–",
    not a division by zero or a mean of nothing."""
    import json

    cut = 150_000
    study = tmp_path / "hammer-study"
    for algo in ("cac", "sac"):
        shutil.copytree(shipped_run(algo), study / f"hammer-v3-{algo}-s0", ignore=_ROLLOUTS)
        short = study / f"hammer-v3-{algo}-s1"
        shutil.copytree(shipped_run(algo), short, ignore=_ROLLOUTS)
        config = json.loads((short / "run.json").read_text())
        config["seed"] = 1
        (short / "run.json").write_text(json.dumps(config))
        for stream in ("train", "eval", "timeline"):
            path = short / f"{stream}.jsonl"
            kept = [
                line for line in path.read_text().splitlines() if json.loads(line)["step"] <= cut
            ]
            path.write_text("\n".join(kept) + "\n")
        for checkpoint in (short / "checkpoints").glob("policy-*.safetensors"):
            if int(checkpoint.stem.split("-")[1]) > cut:
                checkpoint.unlink()
        for evaluation in (short / "posthoc").glob("*.json"):  # of checkpoints not yet saved
            if int(evaluation.stem.rsplit("-", 1)[1]) > cut:
                evaluation.unlink()

    reply = subprocess.run(
        [sys.executable, str(SCRIPT), str(study)], capture_output=True, text=True
    )
    assert reply.returncode == 0, reply.stderr
    assert "nan" not in reply.stdout and "Warning" not in reply.stderr, reply.stderr
    assert reply.stdout.count("Still training: seed 1 (150k of 500k steps)") == 2
    seed_rows = re.findall(r"^\| 1 \| (.*) \|$", reply.stdout, flags=re.MULTILINE)
    # Per algorithm: its summary row (the final window unreached) and its window row, its row
    # beside ACE's figure (no interval after 250k yet).
    assert len(seed_rows) == 6
    summary, windows = seed_rows[0].split(" | "), seed_rows[1].split(" | ")
    assert seed_rows[2].split(" | ")[-1] == "–"
    assert summary[1:3] == ["–", "–"] and summary[-3:] == ["–"] * 3 and " of 750 (" in summary[3]
    assert windows[:3] != ["–"] * 3 and windows[3:] == ["–"] * 7
