"""Scene timings: record + render a 500-step rollout at 320x240, cached frame reads, Viser scene.

    .venv/bin/python benchmarks/render.py [--run RUN] [--step S] [--width 320 --height 240]

RUN (default: a fresh hammer-v3 run holding one untrained checkpoint; render time does not depend
on what the policy learned) is copied to a temp directory with only its run.json and the chosen
checkpoint, so every figure is a cold one and the run itself is left untouched. Figures:

- record: the deterministic 500-step rollout of the checkpoint (policy + physics), seconds;
- render: replaying the recorded states off-screen and writing the JPEG frames, seconds and fps,
  three ways side by side in the same run: `today` (the renderer the issue measured: full
  meshes, one process, built for each render), `simplified` (simplified meshes, otherwise the
  same) and `server` (as `serve`'s render worker renders: simplified meshes, helper processes
  drawing a share, the task's renderer kept between renders; its first pass also starts the
  helpers and builds the renderers, and `server_cold_s` reports it), and the speed-up of
  record + render;
- frame_jpeg: one cached frame as JPEG bytes (what the server answers a slider move with), ms;
- scene: viser server start, scene build (task + meshes), per-frame pose update, ms;
- slider stop to first frame: a real `cac-explain serve` (no cache warming), the render requests
  of a 2 s drag across 10 un-rendered checkpoints (`--drag-checkpoints`), then the seconds from
  the stop until the first frame of the checkpoint stopped on is served; twice: the first drag
  right after the server starts (it imports torch and MuJoCo, starts its helpers, builds its
  renderer), the second across 10 other un-rendered checkpoints once that one is shown.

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
from cac_explain.rendering.drawing import KeptRenderers
from cac_explain.rendering.helper_pool import RenderHelpers
from cac_explain.rendering.offscreen import DEFAULT_MESH_CELLS

# variant: (mesh_cells, as the server renders: helper processes and kept renderers). `today` is
# the renderer before mesh simplification, helpers and kept renderers.
VARIANTS = {"today": (None, False), "simplified": (DEFAULT_MESH_CELLS, False)}
VARIANTS["server"] = (DEFAULT_MESH_CELLS, True)


def untrained_run(path: Path, checkpoints: int = 1) -> Path:
    """A hammer-v3 run with `checkpoints` untrained policies (differently seeded, so each
    rollout differs), at steps 1000, 2000, ..."""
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
        for index in range(checkpoints):
            agent = make_agent("cac", len(OBSERVATION_NAMES), len(ACTION_NAMES), config, seed=index)
            writer.save_policy(
                1000 * (index + 1), agent.policy_state_dict(), {"policy": agent.policy_config()}
            )
    return path


def copy_checkpoint(run: Path, step: int | None, destination: Path) -> tuple[Path, int]:
    cache = RolloutCache(run)
    chosen = cache.nearest_step(step if step is not None else 2**62)
    (destination / "checkpoints").mkdir(parents=True)
    shutil.copy2(run / "run.json", destination / "run.json")
    name = f"policy-{chosen:09d}.safetensors"
    shutil.copy2(run / "checkpoints" / name, destination / "checkpoints" / name)
    return destination, chosen


def slider_stop_to_frame(run: Path, drag_checkpoints: int, drag_seconds: float = 2.0) -> dict:
    """A real `cac-explain serve` on `run` (no rollout rendered yet, no warming): two drags, each
    across `drag_checkpoints` checkpoints (a render request per checkpoint passed, spread over
    `drag_seconds`, as the slider sends them), each followed by the time from the stop until the
    first frame of the checkpoint stopped on can be fetched."""
    import subprocess
    import urllib.error
    import urllib.request

    process = subprocess.Popen(
        [sys.executable, "-m", "cac_explain", "serve", str(run), "--port", "0", "--no-warm-cache"],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    try:
        url = process.stdout.readline().split()[2].rstrip("/")

        def call(path: str, method: str = "GET") -> int:
            request = urllib.request.Request(url + path, method=method)
            try:
                with urllib.request.urlopen(request, timeout=30) as reply:
                    reply.read()
                    return reply.status
            except urllib.error.HTTPError as error:
                return error.code

        with urllib.request.urlopen(url + "/api/runs", timeout=30) as reply:
            run_id = json.loads(reply.read())[0]["id"]
        with urllib.request.urlopen(f"{url}/api/runs/{run_id}/checkpoints", timeout=30) as reply:
            steps = [point["step"] for point in json.loads(reply.read())]
        waits = []
        for drag in range(2):
            walked = steps[drag * drag_checkpoints : (drag + 1) * drag_checkpoints]
            for step in walked:
                call(f"/api/runs/{run_id}/scenes/{step}/render", "POST")
                time.sleep(drag_seconds / len(walked))
            stop = walked[-1]
            stopped = time.perf_counter()
            while call(f"/api/runs/{run_id}/scenes/{stop}/frames/0") != 200:
                if time.perf_counter() - stopped > 300:
                    raise RuntimeError(f"no frame of checkpoint {stop} within 300 s")
                time.sleep(0.05)
            waits.append(time.perf_counter() - stopped)
        return {
            "checkpoints_dragged_across": drag_checkpoints,
            "first_drag_stop_to_first_frame_s": round(waits[0], 3),
            "slider_stop_to_first_frame_s": round(waits[1], 3),
        }
    finally:
        process.terminate()
        process.wait(timeout=30)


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
    parser.add_argument(
        "--drag-checkpoints", type=int, default=10, help="un-rendered checkpoints the drag crosses"
    )
    args = parser.parse_args()

    with tempfile.TemporaryDirectory(prefix="cac-render-bench-") as temp:
        temp_dir = Path(temp)
        if args.run is None:
            source, label = untrained_run(temp_dir / "source"), "untrained hammer-v3 checkpoint"
        else:
            source, label = args.run, str(args.run)
        # Twice each, alternating, the faster kept: the first pass also pays one-time costs
        # (imports, the first env), which would otherwise count against the variant run first.
        timings: dict[str, tuple[float, float]] = {}
        server_cold_s = None
        helpers, renderers = RenderHelpers(), KeptRenderers()
        for attempt in range(2):
            for variant, (mesh_cells, as_server) in VARIANTS.items():
                run, step = copy_checkpoint(source, args.step, temp_dir / f"{variant}-{attempt}")
                cache = RolloutCache(
                    run,
                    mesh_cells=mesh_cells,
                    helpers=helpers if as_server else None,
                    renderers=renderers if as_server else None,
                )
                started = time.perf_counter()
                rollout = cache.record(step)
                record_s = time.perf_counter() - started
                started = time.perf_counter()
                cache.render(step, args.width, args.height)
                render_s = time.perf_counter() - started
                frames = rollout.length
                if as_server and server_cold_s is None:
                    server_cold_s = record_s + render_s
                if variant not in timings or record_s + render_s < sum(timings[variant]):
                    timings[variant] = (record_s, render_s)
                print(
                    f"{variant:>10}: record {record_s:5.2f} s, render {render_s:5.2f} s "
                    f"({frames / render_s:.1f} frames/s), total {record_s + render_s:5.2f} s"
                )
        helpers.close()
        renderers.close()
        print(
            f"{label}, checkpoint {step}: {frames} steps, {args.width}x{args.height}, "
            f"{helpers.processes} helper process(es)"
        )
        record_s, render_s = timings["server"]
        total = record_s + render_s
        today = sum(timings["today"])
        speedup = today / total
        simplified_speedup = today / sum(timings["simplified"])
        print(
            f"record + render {speedup:.2f}x faster than today's renderer (target >= 2x); "
            f"simplified meshes alone {simplified_speedup:.2f}x; the server's first render, "
            f"which starts its helpers and builds its renderer, {server_cold_s:.2f} s"
        )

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

        if args.run is None:
            drag_run = untrained_run(temp_dir / "drag", checkpoints=2 * args.drag_checkpoints)
        else:  # its checkpoints without their rendered rollouts
            drag_run = temp_dir / "drag"
            drag_run.mkdir()
            shutil.copy2(args.run / "run.json", drag_run / "run.json")
            shutil.copytree(args.run / "checkpoints", drag_run / "checkpoints")
        drag = slider_stop_to_frame(drag_run, args.drag_checkpoints)
        print(
            f"slider drag across {drag['checkpoints_dragged_across']} un-rendered checkpoints: "
            f"first frame {drag['slider_stop_to_first_frame_s']:.2f} s after the stop "
            f"(one record + render alone: {total:.2f} s); the first drag after the server "
            f"starts: {drag['first_drag_stop_to_first_frame_s']:.2f} s"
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
        "render_helpers": helpers.processes,
        "server_cold_s": round(server_cold_s, 3),
        "today_record_s": round(timings["today"][0], 3),
        "today_render_s": round(timings["today"][1], 3),
        "simplified_alone_s": round(sum(timings["simplified"]), 3),
        "speedup_vs_today": round(speedup, 2),
        "simplified_alone_speedup_vs_today": round(simplified_speedup, 2),
        **drag,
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
