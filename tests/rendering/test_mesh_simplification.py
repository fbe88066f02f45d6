"""`simplify_meshes`: fewer triangles to draw, the same picture at dashboard size and physics."""

import numpy as np
import pytest

from cac_explain.envs import make
from cac_explain.rendering.offscreen import DEFAULT_MESH_CELLS, FrameRenderer, simplify_meshes


def hammer():
    task = make("metaworld/hammer-v3", seed=0)
    task.reset(seed=0)
    return task


def test_simplified_meshes_are_valid_and_smaller():
    task = hammer()
    model = task.model
    before, after = simplify_meshes(model, DEFAULT_MESH_CELLS)
    assert before == 67_479  # Meta-World's Sawyer arm and the task's objects
    assert 0.1 * before < after < 0.25 * before
    for mesh in range(model.nmesh):
        start, count = model.mesh_faceadr[mesh], model.mesh_facenum[mesh]
        faces = model.mesh_face[start : start + count]
        assert faces.min() >= 0 and faces.max() < model.mesh_vertnum[mesh]
        assert np.all(faces[:, 0] != faces[:, 1]) and np.all(faces[:, 1] != faces[:, 2])
    with pytest.raises(ValueError, match="at least 2"):
        simplify_meshes(model, 1)
    task.close()


def test_the_frame_looks_the_same_and_the_physics_is_unchanged():
    full, simplified = hammer(), hammer()
    frames = []
    for task, cells in ((full, None), (simplified, DEFAULT_MESH_CELLS)):
        with FrameRenderer(task.model, suite=task.suite, mesh_cells=cells) as renderer:
            frames.append(renderer.render(task.data).astype(float))
    difference = np.abs(frames[0] - frames[1])
    assert difference.mean() < 2.0  # of 255: specks at the arm's thin edges, nothing more
    assert np.mean(difference.max(axis=-1) > 64) < 0.01  # under 1% of pixels visibly differ
    actions = np.random.default_rng(0).uniform(-1, 1, (30, 4))
    for action in actions:
        full.step(action)
        simplified.step(action)
    np.testing.assert_array_equal(full.data.qpos, simplified.data.qpos)
    full.close()
    simplified.close()
