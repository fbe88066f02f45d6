"""The Viser scene: a local server, geometry sent once, poses that follow the recorded frames."""

import urllib.request

import numpy as np
import pytest
from rendering_runs import CHECKPOINT_STEPS, SHORT

from cac_explain.rendering import FrameIndexError, NoCheckpointError, RolloutCache
from cac_explain.rendering.scene import SceneServer, body_moves


@pytest.fixture(scope="module")
def scene(rendered_run):
    with SceneServer() as server:
        yield server


def test_server_listens_on_localhost_on_a_free_port(scene):
    assert scene.host == "127.0.0.1" and scene.port > 0
    assert scene.url == f"http://127.0.0.1:{scene.port}/"
    with urllib.request.urlopen(scene.url, timeout=10) as response:
        assert response.status == 200 and b"<html" in response.read().lower()


def test_set_frame_before_show_is_a_clear_error():
    with SceneServer() as fresh, pytest.raises(FrameIndexError, match="show"):
        fresh.set_frame(0)


def test_show_and_set_frame_pose_the_recorded_bodies(scene, rendered_run):
    import mujoco

    shown = scene.show(rendered_run, CHECKPOINT_STEPS[0])
    assert shown["n_frames"] == SHORT and shown["frame"] == 0 and scene.n_frames == SHORT
    model_scene = scene._scene
    model = model_scene.model
    mocap = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "mocap")
    assert body_moves(model, mocap)  # it drives the arm through a weld; it has no geoms itself
    moving = {body.body_id: body for body in model_scene._moving}
    for name in ("hand", "hammer", "right_l0"):
        assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name) in moving
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "tablelink") not in moving
    assert model_scene.n_geoms_sent > 20

    rollout = RolloutCache(rendered_run).get(CHECKPOINT_STEPS[0])
    data = mujoco.MjData(model)
    for index in (SHORT - 1, 3):
        assert scene.set_frame(index) > 0
        data.qpos[:] = rollout.states["qpos"][index]
        data.mocap_pos[:] = rollout.states["mocap_pos"][index]
        data.mocap_quat[:] = rollout.states["mocap_quat"][index]
        mujoco.mj_kinematics(model, data)
        for body_id, body in moving.items():
            np.testing.assert_allclose(body.handle.position, data.xpos[body_id], atol=1e-6)
            np.testing.assert_allclose(body.handle.wxyz, data.xquat[body_id], atol=1e-6)
        assert scene.frame == index
    assert scene.set_frame(3) == 0  # nothing moved: nothing sent


def test_frame_and_step_errors(scene, rendered_run):
    scene.show(rendered_run, CHECKPOINT_STEPS[0])
    for index in (SHORT, -1, 2.0):
        with pytest.raises(FrameIndexError):
            scene.set_frame(index)
    with pytest.raises(NoCheckpointError):
        scene.show(rendered_run, 999)
    assert scene.shown["step"] == CHECKPOINT_STEPS[0]  # a failed show leaves the scene as it was


def test_another_checkpoint_of_the_same_run_keeps_the_geometry(scene, rendered_run):
    scene.show(rendered_run, CHECKPOINT_STEPS[0])
    geometry = scene._scene
    RolloutCache(rendered_run).record(CHECKPOINT_STEPS[1], max_steps=SHORT // 2)
    shown = scene.show(rendered_run, CHECKPOINT_STEPS[1], frame=10**6)
    assert scene._scene is geometry
    assert shown["step"] == CHECKPOINT_STEPS[1] and shown["frame"] == SHORT // 2 - 1
