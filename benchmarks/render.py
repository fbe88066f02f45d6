"""Scene timings: record + render a 500-step rollout at 320x240, cached frame reads, Viser scene.

    .venv/bin/python benchmarks/render.py [--run RUN] [--step S] [--width 320 --height 240]

RUN (default: a fresh hammer-v3 run holding one untrained checkpoint; render time does not depend
on what the policy learned) is copied to a temp directory with only its run.json and the chosen
checkpoint, so every figure is a cold one and the run itself is left untouched. Figures:

- record: the deterministic 500-step rollout of the checkpoint (policy + physics), seconds;
- render: replaying the recorded states off-screen and writing the JPEG frames, seconds and fps;
- frame_jpeg: one cached frame as JPEG bytes (what the server answers a slider move with), ms;
- scene: viser server start, scene build (task + meshes), per-frame pose update, ms.

Last line of output: one JSON object with every figure.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cac_explain.rendering import RolloutCache, SceneServer

TARGET_SECONDS = 10.0  # issue 6: a 500-step 320x240 rollout, replay and render


def untrained_run(path: Path) -> Path:
    from cac_explain.agents import SACConfig, make_agent
    from cac_explain.envs.metaworld import ACTION_NAMES, OBSERVATION_NAMES
    from cac_explain.runs import RunWriter

    config = SACConfig()
    with RunWriter.create(
        path,
        task_id="metaworld/hammer-v3",
        algo="cac",
        config={"agent": config.to_dict()},
        seed=0,
        action_names=ACTION_NAMES,
        observation_names=OBSERVATION_NAMES,
    ) as writer:
        agent = make_agent("cac", len(OBSERVATION_NAMES), len(ACTION_NAMES), config)
        writer.save_policy(1000, agent.policy_state_dict(), {"policy": agent.policy_config()})
    return path


def copy_checkpoint(run: Path, step: int | None, destination: Path) -> tuple[Path, int]:
    cache = RolloutCache(run)
    chosen = cache.nearest_step(step if step is not None else 2**62)
    (destination / "checkpoints").mkdir(parents=True)
    shutil.copy2(run / "run.json", destination / "run.json")
    name = f"policy-{chosen:09d}.safetensors"
    shutil.copy2(run / "checkpoints" / name, destination / "checkpoints" / name)
    return destination, chosen


def percentiles(seconds: list[float]) -> tuple[float, float]:
    ordered = sorted(seconds)
    return (
        round(statistics.median(ordered) * 1e3, 3),
        round(ordered[int(0.95 * (len(ordered) - 1))] * 1e3, 3),
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--run", type=Path, help="a run directory (default: an untrained one)")
    parser.add_argument("--step", type=int, help="any step; its nearest checkpoint is used")
    parser.add_argument("--width", type=int, default=320)
    parser.add_argument("--height", type=int, default=240)
    args = parser.parse_args()

    with tempfile.TemporaryDirectory(prefix="cac-render-bench-") as temp:
        temp_dir = Path(temp)
        if args.run is None:
            source, label = untrained_run(temp_dir / "source"), "untrained hammer-v3 checkpoint"
        else:
            source, label = args.run, str(args.run)
        run, step = copy_checkpoint(source, args.step, temp_dir / "run")
        cache = RolloutCache(run)

        started = time.perf_counter()
        rollout = cache.record(step)
        record_s = time.perf_counter() - started
        started = time.perf_counter()
        cache.render(step, args.width, args.height)
        render_s = time.perf_counter() - started
        frames = rollout.length
        print(f"{label}, checkpoint {step}: {frames} steps, {args.width}x{args.height}")
        print(f"record  {record_s:6.2f} s")
        print(f"render  {render_s:6.2f} s  ({frames / render_s:.1f} frames/s)")
        total = record_s + render_s
        print(f"total   {total:6.2f} s  (target <= {TARGET_SECONDS:.0f} s)")

        reads = []
        for index in list(range(frames)) * 2:
            started = time.perf_counter()
            cache.frame_jpeg(step, index, args.width, args.height)
            reads.append(time.perf_counter() - started)
        jpeg_p50, jpeg_p95 = percentiles(reads)
        print(f"frame_jpeg from cache: p50 {jpeg_p50} ms, p95 {jpeg_p95} ms")

        started = time.perf_counter()
        scene = SceneServer()
        scene_start_s = time.perf_counter() - started
        try:
            started = time.perf_counter()
            scene.show(run, step)
            scene_build_s = time.perf_counter() - started
            updates = []
            for index in range(frames):
                started = time.perf_counter()
                scene.set_frame(index)
                updates.append(time.perf_counter() - started)
            # the same rollout again: another checkpoint of the run would swap only the poses
            started = time.perf_counter()
            scene.show(run, step)
            scene_swap_s = time.perf_counter() - started
        finally:
            scene.close()
        update_p50, update_p95 = percentiles(updates)
        print(
            f"viser scene: start {scene_start_s * 1e3:.0f} ms, build {scene_build_s * 1e3:.0f} ms "
            f"set_frame p50 {update_p50} ms "
            f"p95 {update_p95} ms, same-task swap {scene_swap_s * 1e3:.0f} ms"
        )

    summary = {
        "run": label,
        "checkpoint_step": step,
        "frames": frames,
        "width": args.width,
        "height": args.height,
        "mujoco_gl": os.environ.get("MUJOCO_GL"),
        "cpus": os.cpu_count(),
        "load_average_1min": round(os.getloadavg()[0], 2),
        "record_s": round(record_s, 3),
        "render_s": round(render_s, 3),
        "render_fps": round(frames / render_s, 1),
        "record_and_render_s": round(total, 3),
        "target_s": TARGET_SECONDS,
        "frame_jpeg_p50_ms": jpeg_p50,
        "frame_jpeg_p95_ms": jpeg_p95,
        "scene_server_start_ms": round(scene_start_s * 1e3, 1),
        "scene_build_ms": round(scene_build_s * 1e3, 1),
        "scene_same_task_show_ms": round(scene_swap_s * 1e3, 1),
        "scene_set_frame_p50_ms": update_p50,
        "scene_set_frame_p95_ms": update_p95,
    }
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
