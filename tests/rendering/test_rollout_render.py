"""Off-screen frames of a recorded rollout: the right count, not blank, the right way up, cached."""

import io
import time

import numpy as np
import pytest
from rendering_runs import CHECKPOINT_STEPS, SHORT, TASK_ID

from cac_explain.envs import make
from cac_explain.rendering import (
    FrameIndexError,
    FrameRenderer,
    NotRenderedError,
    RolloutCache,
    UnsafePathError,
)
from cac_explain.runs.layout import FRAMES_INFO

STEP = CHECKPOINT_STEPS[0]
WIDTH, HEIGHT = 64, 48


def decode(jpeg: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(jpeg)).convert("RGB"))


def up_score(renderer: FrameRenderer, task) -> float:
    """Correlation between a visible geom's world height and how high it sits in the frame
    (pixel rows counted upwards): about +1 upright, about -1 upside down."""
    geom_ids = renderer.render_segmentation(task.data)
    heights, rows = [], []
    for geom_id in np.unique(geom_ids[geom_ids >= 0]):
        pixel_rows = np.nonzero(geom_ids == geom_id)[0]
        if len(pixel_rows) >= 4:
            heights.append(task.data.geom_xpos[geom_id, 2])
            rows.append(-pixel_rows.mean())
    assert len(heights) >= 5, "too few geoms in view to judge"
    return float(np.corrcoef(heights, rows)[0, 1])


def test_default_metaworld_camera_is_upright_and_the_corner_camera_is_not():
    task = make(TASK_ID, seed=0)
    task.reset(seed=0)
    with FrameRenderer(task.model, suite=task.suite, width=160, height=120) as renderer:
        assert up_score(renderer, task) > 0.5
    with FrameRenderer(task.model, suite=task.suite, camera="corner") as corner:
        assert up_score(corner, task) < -0.3  # the check tells the two apart


def test_unknown_camera_names_the_cameras_there_are():
    task = make(TASK_ID, seed=0)
    with pytest.raises(ValueError, match="corner"):
        FrameRenderer(task.model, suite=task.suite, camera="nope")


def test_one_frame_per_recorded_step_not_blank(rendered_run):
    cache = RolloutCache(rendered_run)
    directory = cache.frames_dir(STEP, WIDTH, HEIGHT)
    assert sorted(p.name for p in directory.glob("*.jpg")) == [f"{i:06d}.jpg" for i in range(SHORT)]
    assert (directory / FRAMES_INFO).is_file()
    status = cache.status(STEP, WIDTH, HEIGHT)
    assert status["rendered"] and status["n_frames"] == SHORT and status["thumbnail"]
    frames = [decode(cache.frame_jpeg(STEP, i, WIDTH, HEIGHT)) for i in (0, SHORT - 1)]
    for frame in frames:
        assert frame.shape == (HEIGHT, WIDTH, 3)
        assert frame.std() > 20  # a scene, not a flat colour
    assert np.abs(frames[0].astype(int) - frames[1]).mean() > 0.5  # the arm moved


def test_cached_frame_matches_a_fresh_render_of_that_recorded_state(rendered_run):
    """Replay restores each state: frame i rendered on its own equals the cached frame i (up to
    JPEG), and the cached frame is the renderer's image as is (no flip on the way to the file)."""
    cache = RolloutCache(rendered_run)
    rollout = cache.get(STEP)
    task = make(TASK_ID, seed=rollout.reset_seed)
    task.reset(seed=rollout.reset_seed)
    index = SHORT - 1
    with FrameRenderer(task.model, suite=task.suite, width=WIDTH, height=HEIGHT) as renderer:
        task.set_physics_state(rollout.state(index))
        fresh = renderer.render(task.data).astype(int)
    cached = decode(cache.frame_jpeg(STEP, index, WIDTH, HEIGHT)).astype(int)
    difference = np.abs(blocks(fresh) - blocks(cached)).mean()  # block means: JPEG noise evens out
    assert difference < 4
    assert np.abs(blocks(fresh[::-1]) - blocks(cached)).mean() > 3 * difference


def blocks(frame: np.ndarray, size: int = 4) -> np.ndarray:
    height, width, channels = frame.shape
    return frame.reshape(height // size, size, width // size, size, channels).mean(axis=(1, 3))


def test_frame_jpeg_is_fast_from_the_cache(rendered_run):
    cache = RolloutCache(rendered_run)
    cache.frame_jpeg(STEP, 0, WIDTH, HEIGHT)
    started = time.perf_counter()
    for index in range(SHORT):
        cache.frame_jpeg(STEP, index, WIDTH, HEIGHT)
    assert (time.perf_counter() - started) / SHORT < 0.005


def test_frame_errors_say_what_is_missing(rendered_run):
    cache = RolloutCache(rendered_run)
    with pytest.raises(NotRenderedError, match="not rendered"):
        cache.frame_jpeg(STEP, 0, 320, 240)
    with pytest.raises(NotRenderedError):
        cache.frame_jpeg(CHECKPOINT_STEPS[1], 0, WIDTH, HEIGHT)
    for index in (SHORT, -1, 1.5):
        with pytest.raises(FrameIndexError):
            cache.frame_jpeg(STEP, index, WIDTH, HEIGHT)
    with pytest.raises(KeyError, match="no checkpoint"):
        cache.frame_jpeg(1234, 0, WIDTH, HEIGHT)
    with pytest.raises(ValueError):
        cache.frames_dir(STEP, WIDTH, HEIGHT, camera="../../etc")


def test_render_of_a_cached_size_returns_at_once(rendered_run):
    cache = RolloutCache(rendered_run)
    seen = []
    started = time.perf_counter()
    path = cache.render(STEP, WIDTH, HEIGHT, progress=seen.append)
    assert time.perf_counter() - started < 0.1
    assert path == cache.frames_dir(STEP, WIDTH, HEIGHT) and seen == [1.0]


def test_cache_paths_stay_inside_the_run(tmp_path):
    from rendering_runs import write_run

    run = write_run(tmp_path / "run")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (run / "rollouts").symlink_to(elsewhere)
    cache = RolloutCache(run)
    with pytest.raises(UnsafePathError):
        cache.rollout_dir(STEP)
    with pytest.raises(UnsafePathError):
        cache.record(STEP, max_steps=2)
    assert not any(elsewhere.iterdir())


@pytest.mark.parametrize("task_id", ["gym/HalfCheetah-v5", "dmc/cheetah-run"])
def test_locomotion_camera_follows_the_body_and_stays_upright(task_id):
    import mujoco

    task = make(task_id, seed=0)
    task.reset(seed=0)
    state = task.get_physics_state()
    state.qpos[0] += 6.0  # far down the track, out of any fixed view
    task.set_physics_state(state)
    with FrameRenderer(task.model, suite=task.suite, width=96, height=72) as renderer:
        geom_ids = renderer.render_segmentation(task.data)
        body_pixels = np.isin(geom_ids, np.nonzero(task.model.geom_bodyid != 0)[0]).mean()
        assert 0.03 < body_pixels < 0.6
        state.qpos[0] -= 12.0
        task.set_physics_state(state)
        assert isinstance(renderer.camera, mujoco.MjvCamera)
        np.testing.assert_allclose(renderer.render(task.data).shape, (72, 96, 3))
        np.testing.assert_allclose(renderer.camera.lookat, task.data.subtree_com[1])


def test_a_frames_budget_deletes_the_oldest_renders_and_keeps_their_episodes(tmp_path):
    from rendering_runs import CHECKPOINT_STEPS, write_run

    run = write_run(tmp_path / "run")
    first, second = CHECKPOINT_STEPS
    cache = RolloutCache(run)
    for step in CHECKPOINT_STEPS:
        cache.record(step, max_steps=4)
    cache.render(first, 32, 24)
    cache.render(first, 48, 36)  # the same checkpoint at a second size: two renders of it
    one_render = sum(f.stat().st_size for f in cache.frames_dir(first, 48, 36).iterdir())
    # Room for about one render: rendering the second checkpoint evicts the first's two.
    budgeted = RolloutCache(run, frames_budget=int(1.5 * one_render))
    kept = budgeted.render(second, 48, 36)
    assert kept.is_dir()
    assert not cache.frames_dir(first, 32, 24).exists()
    assert not cache.frames_dir(first, 48, 36).exists()
    assert cache.get(first) is not None  # the recorded episode stays: it renders again
    assert cache.status(first, 48, 36)["rendered"] is False
    # Within the budget nothing goes; a budget of 0 keeps only the render just made.
    assert budgeted.evict_frames(10**9) == []
    assert RolloutCache(run, frames_budget=0).render(first, 32, 24).is_dir()
    assert not kept.exists()
    with pytest.raises(ValueError, match="budget"):
        RolloutCache(run, frames_budget=-1)
