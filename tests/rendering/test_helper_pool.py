"""Helper processes draw a share of a render's frames: the same frames, and nothing lost when a
helper dies or the render is abandoned."""

import json
import multiprocessing
import os
import signal
import uuid
from pathlib import Path

import pytest
from rendering_runs import CHECKPOINT_STEPS, write_run

from cac_explain.envs import make
from cac_explain.rendering import RolloutCache
from cac_explain.rendering.drawing import (
    BLOCK_FRAMES,
    CANCEL_FILE,
    KeptRenderers,
    claim_name,
    draw_blocks,
    draw_frames,
    frame_name,
    frame_source,
    missing_frames,
    unfinished_blocks,
)
from cac_explain.rendering.helper_pool import RenderHelpers, ShareRequest
from cac_explain.runs.layout import FRAMES_INFO

WIDTH, HEIGHT = 96, 72
FRAMES = 120  # twelve blocks: enough for a warm helper to take some


def frames_of(directory):
    return {path.name: path.read_bytes() for path in sorted(directory.glob("*.jpg"))}


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    path = write_run(tmp_path_factory.mktemp("runs") / "hammer")
    cache = RolloutCache(path)
    for step in CHECKPOINT_STEPS:
        cache.record(step, max_steps=FRAMES)
    return path


@pytest.fixture(scope="module")
def helpers():
    with RenderHelpers(1) as pool:
        yield pool


@pytest.fixture(scope="module")
def frames_alone(run, tmp_path_factory):
    """Each checkpoint's frames drawn in this process only, kept outside the run."""
    kept = {}
    for step in CHECKPOINT_STEPS:
        cache = RolloutCache(run)
        directory = cache.render(step, WIDTH, HEIGHT)
        kept[step] = frames_of(directory)
        directory.rename(tmp_path_factory.mktemp("alone") / directory.name)
    return kept


def render_with(run, helpers, step, renderers=None):
    cache = RolloutCache(run, helpers=helpers, renderers=renderers)
    directory = cache.render(step, WIDTH, HEIGHT)
    info = json.loads((directory / FRAMES_INFO).read_text())
    frames = frames_of(directory)
    hidden = [name for name in os.listdir(directory) if name.startswith(".")]
    directory.rename(directory.with_name(f".done-{uuid.uuid4().hex}"))
    return info, frames, hidden


def render_until_shared(run, helpers, frames_alone, attempts=20):
    """Render the checkpoints in turn until a helper has drawn a share (a helper that is still
    starting takes none: the asking process does not wait for it); every render's frames must
    be the same bytes as when drawn alone. Returns each render's helper frame count."""
    shares = []
    for attempt in range(attempts):
        step = CHECKPOINT_STEPS[attempt % len(CHECKPOINT_STEPS)]
        info, frames, hidden = render_with(run, helpers, step)
        assert frames == frames_alone[step]
        assert hidden == []  # no claim or cancel markers left in the finished frames
        shares.append(info["frames_drawn_by_helpers"])
        if shares[-1] > 0:
            break
    return shares


def test_a_helper_draws_a_share_and_the_frames_are_the_same_bytes(run, helpers, frames_alone):
    # A helper's renderer is reused for rollouts of other reset seeds: still the same bytes.
    shares = render_until_shared(run, helpers, frames_alone)
    assert 0 < shares[-1] < FRAMES, shares
    shares = render_until_shared(run, helpers, frames_alone)
    assert 0 < shares[-1] < FRAMES, shares


def test_blocks_claimed_by_a_drawer_that_died_are_found_and_drawn(run, tmp_path):
    cache = RolloutCache(run)
    rollout = cache.get(CHECKPOINT_STEPS[0])
    (tmp_path / claim_name(1)).touch()  # taken by someone who never drew them
    (tmp_path / claim_name(3)).touch()
    task = make(rollout.task_id, seed=rollout.reset_seed)
    task.reset(seed=rollout.reset_seed)
    with frame_source(task, WIDTH, HEIGHT, None, 20) as draw:
        drawn = draw_blocks(rollout, task, draw, tmp_path)
        missing = missing_frames(tmp_path, rollout.length)
        assert drawn == rollout.length - 2 * BLOCK_FRAMES
        assert missing == [*range(BLOCK_FRAMES, 2 * BLOCK_FRAMES), *range(30, 40)]
        draw_frames(rollout, task, draw, tmp_path, missing)
    task.close()
    assert missing_frames(tmp_path, rollout.length) == []
    assert (tmp_path / frame_name(rollout.length - 1)).stat().st_size > 0


def test_after_the_cancel_file_no_block_is_started_and_claims_in_progress_are_seen(run, tmp_path):
    cache = RolloutCache(run)
    rollout = cache.get(CHECKPOINT_STEPS[0])
    (tmp_path / claim_name(2)).touch()  # claimed by a drawer still at work
    assert unfinished_blocks(tmp_path, rollout.length) == [2]
    (tmp_path / CANCEL_FILE).touch()
    task = make(rollout.task_id, seed=rollout.reset_seed)
    task.reset(seed=rollout.reset_seed)
    with frame_source(task, WIDTH, HEIGHT, None, 20) as draw:
        assert draw_blocks(rollout, task, draw, tmp_path) == 0
        draw_frames(rollout, task, draw, tmp_path, range(20, 30))
    task.close()
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == [
        CANCEL_FILE,
        claim_name(2),
    ]  # no claim taken after the cancel, no half-written frame left
    assert unfinished_blocks(tmp_path, rollout.length) == []


def test_a_killed_helper_loses_no_frame_and_is_replaced(run, frames_alone):
    others = {child.pid for child in multiprocessing.active_children()}
    with RenderHelpers(1) as pool:
        render_with(run, pool, CHECKPOINT_STEPS[0])  # the helper is started
        started = [c for c in multiprocessing.active_children() if c.pid not in others]
        assert len(started) == 1
        for child in started:
            os.kill(child.pid, signal.SIGKILL)
            child.join(10)
        _, frames, _ = render_with(run, pool, CHECKPOINT_STEPS[1])
        assert frames == frames_alone[CHECKPOINT_STEPS[1]]
        # The pool noticed the death and starts a new helper, which (once it is up, a render or
        # two later) takes its share again.
        shares = render_until_shared(run, pool, frames_alone)
        assert shares[-1] > 0, shares


class Abandoned(Exception):
    pass


def test_an_abandoned_render_stops_its_helpers_and_leaves_nothing(run, helpers, frames_alone):
    step = CHECKPOINT_STEPS[1]
    cache = RolloutCache(run, helpers=helpers)

    def preempt(done):
        if done >= 0.25:
            raise Abandoned

    with pytest.raises(Abandoned):
        cache.render(step, WIDTH, HEIGHT, progress=preempt)
    rollout_dir = cache.rollout_dir(step)
    assert [path.name for path in rollout_dir.iterdir() if ".tmp-" in path.name] == []
    assert not cache.status(step, WIDTH, HEIGHT)["rendered"]
    # Nothing left running in the helper: the next render is whole and the same.
    _, frames, _ = render_with(run, helpers, step)
    assert frames == frames_alone[step]


def _process_state(pid: int) -> str:
    """The kernel's view of a process: "gone", or its State ("S (sleeping)", "Z (zombie)")."""
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except FileNotFoundError:
        return "gone"
    return next(
        line.split(":", 1)[1].strip() for line in text.splitlines() if line.startswith("State:")
    )


def test_closing_the_pool_stops_a_helper_at_work_without_waiting_for_it(run, tmp_path):
    """A server stopping while a helper starts up or draws for a render nobody waits for any
    more: close ends the helper, rather than waiting for its share (a minute, for a niced helper
    starting on a busy machine)."""
    others = {child.pid for child in multiprocessing.active_children()}
    frames_dir = tmp_path / "abandoned"
    frames_dir.mkdir()
    pool = RenderHelpers(1)
    request = ShareRequest(
        RolloutCache(run).rollout_dir(CHECKPOINT_STEPS[0]), frames_dir, WIDTH, HEIGHT, None, None
    )
    (share,) = pool.share(request)
    started = [c for c in multiprocessing.active_children() if c.pid not in others]
    assert len(started) == 1
    helper = started[0]
    # The pool's own helper (what close() ends), not a process some other pool started.
    assert list(pool._executor._processes) == [helper.pid]
    pool.close()
    helper.join(timeout=10)
    # Ended, whoever reaped it: when the pool's manager thread and close() wait on the same
    # helper, multiprocessing's own record of the exit can lag (is_alive() still true).
    state = _process_state(helper.pid)
    assert not helper.is_alive() or state == "gone" or state.startswith("Z"), (
        state,
        helper.exitcode,
    )
    # Not finished by its helper: cancelled, broken, or left pending by the stopped pool.
    assert not share.done() or share.cancelled() or share.exception() is not None
    assert len(list(frames_dir.glob("*.jpg"))) < FRAMES


def test_a_kept_renderer_draws_each_rollout_as_a_fresh_one_does(run, helpers, frames_alone):
    renderers = KeptRenderers()
    try:
        for step in (*CHECKPOINT_STEPS, CHECKPOINT_STEPS[0]):
            _, frames, _ = render_with(run, helpers, step, renderers)
            assert frames == frames_alone[step]
    finally:
        renderers.close()


def test_no_helpers_means_every_frame_here(run, frames_alone):
    info, frames, _ = render_with(run, RenderHelpers(0), CHECKPOINT_STEPS[0])
    assert info["frames_drawn_by_helpers"] == 0
    assert frames == frames_alone[CHECKPOINT_STEPS[0]]


def test_helper_count_must_not_be_negative():
    with pytest.raises(ValueError, match=">= 0"):
        RenderHelpers(-1)
