"""`cac-explain render RUN [--step S]`: record and render the rollout of a checkpoint."""

from __future__ import annotations

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "render",
        help="record and render the rollout of a checkpoint into the run's rollout cache",
        description="Record the deterministic rollout of the checkpoint nearest STEP (from the "
        "run's first evaluation seed) and render it off-screen to JPEG frames under "
        "RUN/rollouts/; prints where the files are (JSON on the last line).",
    )
    parser.add_argument("run", metavar="RUN", help="run directory")
    parser.add_argument(
        "--step", type=int, help="any step; the nearest checkpoint is used (default: the last)"
    )
    parser.add_argument("--width", type=int, default=320, help="frame width (default 320)")
    parser.add_argument("--height", type=int, default=240, help="frame height (default 240)")
    parser.add_argument(
        "--camera", help="a camera of the model, or 'free' (default: the suite's camera)"
    )
    parser.add_argument(
        "--episode", type=int, default=0, help="evaluation episode seed index (default 0)"
    )
    parser.add_argument(
        "--max-steps", type=int, help="cut the episode short (a quick preview); re-records"
    )
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    import json
    import sys
    import time

    from cac_explain.rendering import RenderingError, RolloutCache
    from cac_explain.runs import RunStoreError

    started = time.perf_counter()
    try:
        cache = RolloutCache(args.run, episode=args.episode)
        step = cache.nearest_step(args.step if args.step is not None else 2**62)
        if args.max_steps is not None:
            cache.record(step, max_steps=args.max_steps)
        frames = cache.render(step, args.width, args.height, args.camera)
        status = cache.status(step, args.width, args.height, args.camera)
    except (RenderingError, RunStoreError, FileNotFoundError, ValueError) as error:
        print(f"cac-explain render: {error}", file=sys.stderr)
        return 2
    summary = status["summary"] or {}
    print(f"checkpoint {step}: {status['n_frames']} frames, return {summary.get('episode_return')}")
    print(f"rollout   {cache.rollout_dir(step)}")
    print(f"frames    {frames}")
    print(f"thumbnail {cache.thumbnail_path(step)}")
    result = {
        "step": step,
        "n_frames": status["n_frames"],
        "rollout_dir": str(cache.rollout_dir(step)),
        "frames_dir": str(frames),
        "thumbnail": str(cache.thumbnail_path(step)),
        "seconds": round(time.perf_counter() - started, 3),
    }
    print(json.dumps(result))
    return 0
