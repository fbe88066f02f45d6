"""The rollout as a 3D scene in Viser: the model's geoms sent once as meshes, then body poses.

A small bridge of our own rather than `mjviser` (see docs/rendering.md for the comparison):
every visible geom becomes one viser mesh, static geoms placed in the world once, the others
under one frame per moving body (joints or mocap: Meta-World's hand), so a frame change sends
only the poses of the bodies that moved.
"""

from __future__ import annotations

import os
import threading
from dataclasses import dataclass
from typing import Any

import numpy as np

from cac_explain.rendering.errors import FrameIndexError, RenderingError
from cac_explain.rendering.offscreen import (
    CameraPose,
    default_camera,
    material_rgba,
    simplify_meshes,
)

# MuJoCo's default mjvOption shows geom groups 0-2; higher groups hold collision geometry.
VISIBLE_GEOM_GROUPS = 3
# An infinite plane (size 0) is drawn as a square this many metres across.
INFINITE_PLANE_SIZE = 10.0
# Poses that moved less than this (metres, quaternion components) are not sent again.
POSE_TOLERANCE = 1e-6


# The id of the notice Viser's page shows, unasked, when the browser's WebGL runs in software
# (viser client/src/BrowserWarning.tsx). The dashboard says so itself and starts the 3D view off
# there; inside the small embedded view the notice would cover most of the scene.
SOFTWARE_WEBGL_NOTICE = "webgl-software-rendering"
# The page shows it after connecting; dismiss it then and once more after this delay (s).
NOTICE_DISMISS_DELAY = 1.5


def _dismiss_software_webgl_notice(client: Any) -> None:
    """Ask a newly connected Viser page to close its software-WebGL notice. Viser has no public
    call for a notice it did not send, so its RemoveNotificationMessage goes out directly; with
    a Viser that no longer has it, the notice simply stays."""
    try:
        from viser._messages import RemoveNotificationMessage

        send = client._websock_connection.queue_message
    except (ImportError, AttributeError):
        return
    send(RemoveNotificationMessage(SOFTWARE_WEBGL_NOTICE))
    timer = threading.Timer(
        NOTICE_DISMISS_DELAY, send, args=(RemoveNotificationMessage(SOFTWARE_WEBGL_NOTICE),)
    )
    timer.daemon = True
    timer.start()


@dataclass
class _MovingBody:
    body_id: int
    handle: Any  # viser FrameHandle
    position: np.ndarray
    wxyz: np.ndarray


class ModelScene:
    """The geometry of one MuJoCo model in a viser scene, posed from qpos and mocap poses."""

    def __init__(self, server: Any, model: Any, *, root: str = "/mujoco") -> None:
        import mujoco

        self.model = model
        self.data = mujoco.MjData(model)
        self._server = server
        self._root = root
        mujoco.mj_kinematics(model, self.data)
        self._moving: list[_MovingBody] = []
        with server.atomic():
            # Removing this root later removes every node under it.
            self._root_handle = server.scene.add_frame(root, show_axes=False)
            self._add_geometry()

    @property
    def n_geoms_sent(self) -> int:
        return self._n_geoms_sent

    def set_pose(self, qpos: np.ndarray, mocap_pos: np.ndarray, mocap_quat: np.ndarray) -> int:
        """Pose every body from this state; returns how many body poses were sent."""
        import mujoco

        self.data.qpos[:] = qpos
        if self.model.nmocap:
            self.data.mocap_pos[:] = mocap_pos
            self.data.mocap_quat[:] = mocap_quat
        mujoco.mj_kinematics(self.model, self.data)
        sent = 0
        with self._server.atomic():
            for body in self._moving:
                position = self.data.xpos[body.body_id]
                wxyz = self.data.xquat[body.body_id]
                if np.allclose(position, body.position, rtol=0, atol=POSE_TOLERANCE) and (
                    np.allclose(wxyz, body.wxyz, rtol=0, atol=POSE_TOLERANCE)
                ):
                    continue
                body.position, body.wxyz = position.copy(), wxyz.copy()
                body.handle.position = body.position
                body.handle.wxyz = body.wxyz
                sent += 1
        return sent

    def remove(self) -> None:
        self._root_handle.remove()

    def _add_geometry(self) -> None:
        import mujoco

        model, data = self.model, self.data
        scene = self._server.scene
        self._n_geoms_sent = 0
        static_root = f"{self._root}/static"
        scene.add_frame(static_root, show_axes=False)
        body_frames: dict[int, str] = {}
        for geom_id in range(model.ngeom):
            if model.geom_group[geom_id] >= VISIBLE_GEOM_GROUPS:
                continue
            rgba = geom_rgba(model, geom_id)
            if rgba[3] <= 0:
                continue
            mesh = geom_mesh(model, geom_id)
            if mesh is None:
                continue
            vertices, faces = mesh
            body_id = int(model.geom_bodyid[geom_id])
            if body_moves(model, body_id):
                if body_id not in body_frames:
                    body_frames[body_id] = self._add_body_frame(body_id)
                parent = body_frames[body_id]
                position, wxyz = model.geom_pos[geom_id], model.geom_quat[geom_id]
            else:
                parent = static_root
                position = data.geom_xpos[geom_id]
                wxyz = np.empty(4)
                mujoco.mju_mat2Quat(wxyz, data.geom_xmat[geom_id])
            scene.add_mesh_simple(
                f"{parent}/geom_{geom_id}",
                vertices=vertices,
                faces=faces,
                color=tuple(round(float(c) * 255) for c in rgba[:3]),
                opacity=None if rgba[3] >= 1 else float(rgba[3]),
                position=tuple(position),
                wxyz=tuple(wxyz),
                cast_shadow=False,
                receive_shadow=False,
            )
            self._n_geoms_sent += 1

    def _add_body_frame(self, body_id: int) -> str:
        name = f"{self._root}/body_{body_id}"
        position = self.data.xpos[body_id].copy()
        wxyz = self.data.xquat[body_id].copy()
        handle = self._server.scene.add_frame(
            name, show_axes=False, position=tuple(position), wxyz=tuple(wxyz)
        )
        self._moving.append(_MovingBody(body_id, handle, position, wxyz))
        return name


def body_moves(model: Any, body_id: int) -> bool:
    """Whether the body can move: a mocap body, or one not welded to the world."""
    return bool(model.body_mocapid[body_id] >= 0 or model.body_weldid[body_id] != 0)


def geom_rgba(model: Any, geom_id: int) -> np.ndarray:
    """The geom's colour as MuJoCo draws it without textures: its material's (see
    `material_rgba`: a wooden table stays brown), else the geom's own rgba."""
    material = int(model.geom_matid[geom_id])
    if material < 0:
        return np.clip(model.geom_rgba[geom_id].astype(float), 0, 1)
    return material_rgba(model, material)


def geom_mesh(model: Any, geom_id: int) -> tuple[np.ndarray, np.ndarray] | None:
    """(vertices, faces) of a geom in its own frame; None for types drawn without a surface."""
    import mujoco
    import trimesh

    geom_type = int(model.geom_type[geom_id])
    size = model.geom_size[geom_id]
    types = mujoco.mjtGeom
    if geom_type == types.mjGEOM_MESH:
        mesh_id = int(model.geom_dataid[geom_id])
        vert_start, vert_count = int(model.mesh_vertadr[mesh_id]), int(model.mesh_vertnum[mesh_id])
        face_start, face_count = int(model.mesh_faceadr[mesh_id]), int(model.mesh_facenum[mesh_id])
        vertices = model.mesh_vert[vert_start : vert_start + vert_count]
        faces = model.mesh_face[face_start : face_start + face_count]
        return vertices.astype(np.float32), faces.astype(np.uint32)
    if geom_type == types.mjGEOM_BOX:
        shape = trimesh.creation.box(extents=2 * size)
    elif geom_type == types.mjGEOM_SPHERE:
        shape = trimesh.creation.icosphere(subdivisions=2, radius=size[0])
    elif geom_type == types.mjGEOM_ELLIPSOID:
        shape = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
        shape.apply_scale(size)
    elif geom_type == types.mjGEOM_CAPSULE:
        shape = trimesh.creation.capsule(height=2 * size[1], radius=size[0], count=[16, 8])
    elif geom_type == types.mjGEOM_CYLINDER:
        shape = trimesh.creation.cylinder(radius=size[0], height=2 * size[1], sections=16)
    elif geom_type == types.mjGEOM_PLANE:
        half_x = size[0] if size[0] > 0 else INFINITE_PLANE_SIZE / 2
        half_y = size[1] if size[1] > 0 else INFINITE_PLANE_SIZE / 2
        vertices = np.array(
            [[-half_x, -half_y, 0], [half_x, -half_y, 0], [half_x, half_y, 0], [-half_x, half_y, 0]]
        )
        return vertices.astype(np.float32), np.array([[0, 1, 2], [0, 2, 3]], dtype=np.uint32)
    else:  # height fields, SDFs: not drawn in this view
        return None
    return shape.vertices.astype(np.float32), shape.faces.astype(np.uint32)


class SceneServer:
    """A viser server showing one rollout; the dashboard embeds its client page (`url`) in an
    iframe and calls `set_frame` as its slider moves. Thread-safe.

    The geometry is rebuilt only when the task or the episode's reset seed changes (Meta-World
    places objects model-side at reset); another checkpoint of the same run only swaps the poses.
    """

    def __init__(self, host: str = "127.0.0.1", port: int = 0) -> None:
        import viser

        self._server = viser.ViserServer(host=host, port=port, verbose=False)
        self._server.scene.world_axes.visible = False
        # Embedded in the dashboard: the scene fills the frame (the control panel starts
        # minimised); no logo, no share button (nothing leaves this machine).
        self._server.gui.configure_theme(show_logo=False, show_share_button=False)
        self._server.gui.main_panel.minimize()
        self._server.on_client_connect(_dismiss_software_webgl_notice)
        self._lock = threading.RLock()
        self._scene: ModelScene | None = None
        self._scene_key: tuple[str, int] | None = None
        self._rollout: Any = None
        self._frame: int | None = None
        self._shown: dict[str, Any] | None = None

    @property
    def host(self) -> str:
        return self._server.get_host()

    @property
    def port(self) -> int:
        return self._server.get_port()

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}/"

    @property
    def n_frames(self) -> int:
        with self._lock:
            return 0 if self._rollout is None else self._rollout.length

    @property
    def frame(self) -> int | None:
        with self._lock:
            return self._frame

    @property
    def shown(self) -> dict[str, Any] | None:
        """What is on screen: run, step, episode, task_id, n_frames, frame (None before `show`)."""
        with self._lock:
            return None if self._shown is None else {**self._shown, "frame": self._frame}

    def show(
        self,
        run_path: str | os.PathLike[str],
        step: int,
        *,
        episode: int = 0,
        frame: int = 0,
    ) -> dict[str, Any]:
        """Show the rollout of checkpoint `step` (recorded now if not cached: about a second for
        a 500-step Meta-World episode) at `frame`. NoCheckpointError for a step without one."""
        from cac_explain.envs import make
        from cac_explain.rendering.cache import RolloutCache

        cache = RolloutCache(run_path, episode=episode)
        rollout = cache.get_or_record(step)
        key = (rollout.task_id, rollout.reset_seed)
        with self._lock:
            if key != self._scene_key:
                task = make(rollout.task_id, seed=rollout.reset_seed)
                try:
                    if task.simulator != "mujoco":
                        raise RenderingError(
                            f"the 3D scene is drawn from a MuJoCo model; {rollout.task_id} runs "
                            f"on {task.simulator or 'no physics engine'}, so it has no 3D "
                            "scene (its rendered frames show the rollout)"
                        )
                    task.reset(seed=rollout.reset_seed)
                    if self._scene is not None:
                        self._scene.remove()
                    # The frames' simplification: a sixth of the triangles for the browser to
                    # draw, which decides the frame rate under software WebGL.
                    simplify_meshes(task.model)
                    self._scene = ModelScene(self._server, task.model)
                    self._scene_key = key
                    self._aim_initial_camera(task.suite, task.model)
                finally:
                    task.close()
            self._rollout = rollout
            self._shown = {
                "run": str(cache.run_path),
                "step": rollout.checkpoint_step,
                "episode": episode,
                "task_id": rollout.task_id,
                "n_frames": rollout.length,
            }
            self._frame = None
            if rollout.length:
                self.set_frame(min(max(frame, 0), rollout.length - 1))
            return self.shown  # type: ignore[return-value]

    def set_frame(self, index: int) -> int:
        """Pose the scene as in frame `index` of the shown rollout; returns the body poses sent.
        FrameIndexError outside the rollout (or before `show`)."""
        with self._lock:
            if self._rollout is None or self._scene is None:
                raise FrameIndexError("no rollout shown yet; call show(run, step) first")
            length = self._rollout.length
            if isinstance(index, bool) or not isinstance(index, (int, np.integer)):
                raise FrameIndexError(f"frame index must be an int, got {index!r}")
            if not 0 <= index < length:
                raise FrameIndexError(f"frame {index} outside 0..{length - 1}")
            states = self._rollout.states
            sent = self._scene.set_pose(
                states["qpos"][index], states["mocap_pos"][index], states["mocap_quat"][index]
            )
            self._frame = int(index)
            return sent

    def close(self) -> None:
        self._server.stop()

    def __enter__(self) -> SceneServer:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()

    def _aim_initial_camera(self, suite: str, model: Any) -> None:
        camera = default_camera(suite)
        if not isinstance(camera, CameraPose):
            center = np.asarray(model.stat.center, dtype=float)
            camera = CameraPose(tuple(center), 1.5 * float(model.stat.extent), 90.0, -20.0)
        self._server.initial_camera.look_at = camera.lookat
        self._server.initial_camera.position = tuple(camera.position())
