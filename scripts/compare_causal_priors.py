"""Recompute a run's causal weights at every interval under each causal prior, from its replay
buffer, to compare what `sink`, `order` and `raw` (the ACE code's way) say on policy data.

Reads the newest resume state read-only (the run may still be training). Prints one line per
interval and, last, one JSON object with every weight vector and the agreement between priors.
Usage: python scripts/compare_causal_priors.py RUN_DIR [--raw-every K]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from cac_explain.causal import ColumnLayout, causal_weights
from cac_explain.runs import open_run
from cac_explain.runs.checkpoints import load_tensors
from cac_explain.runs.layout import resume_markers, resume_paths


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run", type=Path)
    parser.add_argument(
        "--raw-every", type=int, default=5, help="run the slow raw (ACE) prior every K intervals"
    )
    args = parser.parse_args()

    run = open_run(args.run)
    interval, samples = run.train_config.causal_interval, run.train_config.causal_samples
    markers = resume_markers(args.run)
    if not markers:
        raise SystemExit(f"{args.run} has no resume state yet")
    state_step = markers[-1][0]
    tensors, _ = load_tensors(resume_paths(args.run, state_step)[0])
    size, position = int(tensors["replay.size"]), int(tensors["replay.position"])
    if size != state_step:
        raise SystemExit("the replay ring has wrapped: older intervals are gone")
    chronological = (position - size + np.arange(size)) % size
    observations = tensors["replay.obs"].double().numpy()[chronological]
    actions = tensors["replay.actions"].double().numpy()[chronological]
    rewards = tensors["replay.rewards"].double().numpy()[chronological]
    layout = ColumnLayout(observations.shape[1], actions.shape[1])
    names = run.action_names

    rows = []
    for k, step in enumerate(range(interval, state_step + 1, interval)):
        window = slice(max(0, step - samples), step)
        data = layout.stack(observations[window], actions[window], rewards[window])
        row = {"step": step}
        for prior in ("sink", "order", "raw"):
            if prior == "raw" and k % args.raw_every:
                continue
            result = causal_weights(
                data,
                layout,
                method="ace" if prior == "raw" else "directlingam",
                reward_as_sink=prior == "sink",
            )
            row[prior] = [round(float(w), 4) for w in result.weights]
            row[f"{prior}_nonzero_actions"] = int(np.count_nonzero(result.action_coefficients))
            row[f"{prior}_seconds"] = round(result.seconds, 3)
            if result.reward_position is not None:
                row[f"{prior}_reward_position"] = result.reward_position
        rows.append(row)
        print(
            f"step {step:>8}  "
            + "  ".join(f"{p} {row[p]}" for p in ("sink", "order", "raw") if p in row),
            flush=True,
        )

    def distance(a: str, b: str) -> float | None:
        pairs = [(r[a], r[b]) for r in rows if a in r and b in r]
        if not pairs:
            return None
        return float(np.mean([np.abs(np.subtract(x, y)).max() for x, y in pairs]))

    summary = {
        "run": str(args.run),
        "action_names": names,
        "intervals": len(rows),
        "mean_max_abs_diff_sink_order": distance("sink", "order"),
        "mean_max_abs_diff_sink_raw": distance("sink", "raw"),
        "mean_max_abs_diff_order_raw": distance("order", "raw"),
        "non_uniform_intervals": {
            p: sum(1 for r in rows if p in r and max(r[p]) - min(r[p]) > 1e-3)
            for p in ("sink", "order", "raw")
        },
        "rows": rows,
    }
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
