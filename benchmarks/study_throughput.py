"""The hammer study's speed: two training runs side by side, as the study runs them.

    .venv/bin/python benchmarks/study_throughput.py [--steps 3000] [--from-step 1000]

CAC and SAC on metaworld/hammer-v3 with the `fast` preset, one torch thread each, each its own
`cac-explain train` process at the same time (the study's two cores), once with the default
update (the baseline) and once with `--compile-losses`, in the order default, compiled,
compiled, default so that drift in what else the machine does hits both alike; the faster pass
of each is kept. A figure is a run's median env steps/s over its train records after
`--from-step` (the compile happens at the first updates, before it). The default warm-up holds:
uniform random actions for the first 10000 steps with updates from one batch on, so every step
measured here is an update step, as almost all of a 500k-step run is.
Last line of output: one JSON object with every figure.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cac_explain.runs.run_info import machine_description

TASK = "metaworld/hammer-v3"
ALGOS = ("cac", "sac")


def pair_steps_per_s(folder: Path, steps: int, from_step: int, compiled: bool) -> dict[str, float]:
    """Both algorithms trained side by side; each run's median env steps/s after `from_step`."""
    processes = {}
    for algo in ALGOS:
        command = [
            sys.executable, "-m", "cac_explain", "train", TASK, "--algo", algo,
            "--preset", "fast", "--steps", str(steps), "--torch-threads", "1",
            "--eval-episodes", "0", "--train-log-every", "250", "--no-progress",
            "--run", str(folder / algo),
            *(["--compile-losses"] if compiled else []),
        ]  # fmt: skip
        # The resolved configuration goes to stderr: kept in a log beside the run.
        log = (folder / f"{algo}.log").open("w")
        processes[algo] = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT)
    figures = {}
    for algo, process in processes.items():
        if process.wait() != 0:
            raise RuntimeError(f"the {algo} run failed (exit {process.returncode})")
        records = [json.loads(line) for line in (folder / algo / "train.jsonl").open()]
        rates = [r["steps_per_s"] for r in records if r["step"] > from_step]
        figures[algo] = statistics.median(rates)
    return figures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000, help="env steps of each run")
    parser.add_argument("--from-step", type=int, default=1000, help="first step measured")
    args = parser.parse_args()
    machine = machine_description()
    print(f"{machine['cpu']}, {machine['logical_cpus']} logical CPUs; {TASK}, fast preset")
    best: dict[str, dict[str, float]] = {}
    for variant in ("default", "compiled", "compiled", "default"):
        with tempfile.TemporaryDirectory() as folder:
            figures = pair_steps_per_s(Path(folder), args.steps, args.from_step,
                                       variant == "compiled")  # fmt: skip
        print(f"{variant:>9}: " + ", ".join(f"{a} {v:.1f}" for a, v in figures.items()), flush=True)
        kept = best.setdefault(variant, figures)
        if sum(figures.values()) > sum(kept.values()):
            best[variant] = figures
    ratio = sum(best["compiled"].values()) / sum(best["default"].values())
    print(
        "env steps/s each, side by side, one thread each (faster pass): default "
        + ", ".join(f"{a} {v:.1f}" for a, v in best["default"].items())
        + "; compiled "
        + ", ".join(f"{a} {v:.1f}" for a, v in best["compiled"].items())
        + f"; compiled / default {ratio:.3f}"
    )
    print(json.dumps({"machine": machine, "steps": args.steps, "from_step": args.from_step,
                      **best, "compiled_over_default": ratio}))  # fmt: skip


if __name__ == "__main__":
    main()
