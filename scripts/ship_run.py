"""Copy a (possibly still training) run into a compact, shippable run directory.

Keeps run.json and every complete record, and `--checkpoints` policy checkpoints spread evenly
over training (the first and the newest always), cast to `--dtype`. Resume states (optimisers,
replay buffer) are left behind: a shipped run is for reading and explaining, not for resuming.
Usage: python scripts/ship_run.py SOURCE_RUN DEST_DIR [--checkpoints 25] [--dtype float16]
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

import numpy as np
import torch

from cac_explain.runs import STREAMS, open_run
from cac_explain.runs.checkpoints import load_tensors, save_tensors
from cac_explain.runs.layout import RUN_FILE, policy_path, stream_path


def spread(steps: list[int], count: int) -> list[int]:
    """`count` of `steps` spread evenly over their range, first and last included."""
    if len(steps) <= count:
        return steps
    wanted = np.linspace(steps[0], steps[-1], count)
    return sorted({min(steps, key=lambda s, w=w: abs(s - w)) for w in wanted})


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("source", type=Path)
    parser.add_argument("dest", type=Path)
    parser.add_argument("--checkpoints", type=int, default=25)
    parser.add_argument("--dtype", choices=("float16", "float32"), default="float16")
    args = parser.parse_args()

    run = open_run(args.source, strict=True)
    if args.dest.exists():
        shutil.rmtree(args.dest)
    (args.dest / "checkpoints").mkdir(parents=True)
    shutil.copyfile(args.source / RUN_FILE, args.dest / RUN_FILE)

    # Records up to the newest checkpoint only, so the shipped run is one consistent snapshot.
    last_step = run.checkpoints[-1][0]
    for stream in STREAMS:
        with stream_path(args.dest, stream).open("w") as out:
            for record in run.records(stream):
                if record["step"] <= last_step:
                    out.write(json.dumps(record, allow_nan=False) + "\n")

    dtype = getattr(torch, args.dtype)
    kept = spread([step for step, _ in run.checkpoints], args.checkpoints)
    for step in kept:
        tensors, metadata = load_tensors(policy_path(args.source, step))
        header = {**metadata, "dtype": args.dtype}
        save_tensors(policy_path(args.dest, step), tensors, header, dtype)
    size = sum(f.stat().st_size for f in args.dest.rglob("*") if f.is_file())
    print(
        json.dumps(
            {"dest": str(args.dest), "last_step": last_step, "checkpoints": kept, "bytes": size}
        )
    )


if __name__ == "__main__":
    main()
