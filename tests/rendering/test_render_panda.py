"""A panda-gym (PyBullet) run in the rollout cache: recorded, replayed and drawn with the
TinyRenderer; the Viser 3D scene, which needs a MuJoCo model, says so instead of failing."""

import numpy as np
import pytest
from support.runs import SMALL_AGENT, RunBuilder

from cac_explain.envs import make
from cac_explain.rendering import RenderingError, RolloutCache
from cac_explain.rendering.scene import SceneServer

TASK_ID = "panda/PandaPush-v3"
STEP = 1000
FRAMES = 12


@pytest.fixture(scope="module")
def panda_run(tmp_path_factory):
    task = make(TASK_ID)
    path = tmp_path_factory.mktemp("runs") / "panda"
    names = {"action_names": task.action_names, "observation_names": task.observation_names}
    config = {"agent": SMALL_AGENT.to_dict()}
    with RunBuilder(path, task_id=TASK_ID, config=config, seed=4, **names) as run:
        run.policy(STEP)
    task.close()
    cache = RolloutCache(path)
    cache.record(STEP, max_steps=FRAMES)
    return path


def test_recorded_states_replay_the_observations(panda_run):
    rollout = RolloutCache(panda_run).get(STEP)
    assert rollout.length == FRAMES and rollout.success is not None
    assert rollout.states["mocap_pos"].shape == (FRAMES, 0, 3)
    task = make(TASK_ID, seed=rollout.reset_seed)
    task.reset(seed=rollout.reset_seed)
    for index in (0, FRAMES - 1):
        restored = task.set_physics_state(rollout.state(index))
        # everything but the end-effector (a link frame cached one substep behind) is exact
        np.testing.assert_array_equal(restored[6:], rollout.observations[index][6:])
        np.testing.assert_allclose(restored[:3], rollout.observations[index][:3], atol=0.01)
    task.close()


def test_frames_are_rendered_with_the_tiny_renderer(panda_run):
    from PIL import Image

    cache = RolloutCache(panda_run)
    directory = cache.render(STEP, width=64, height=48)
    assert cache.status(STEP, 64, 48)["rendered"]
    frames = [np.asarray(Image.open(directory / f"{i:06d}.jpg")) for i in (0, FRAMES - 1)]
    assert all(frame.shape == (48, 64, 3) and frame.std() > 0 for frame in frames)
    assert cache.thumbnail_path(STEP).is_file()
    with pytest.raises(ValueError, match="PyBullet"):
        cache.render(STEP, width=64, height=48, camera="corner")


def test_the_3d_scene_is_a_clear_error(panda_run):
    with SceneServer() as scene, pytest.raises(RenderingError, match="MuJoCo model"):
        scene.show(panda_run, STEP)
