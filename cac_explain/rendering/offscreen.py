"""Off-screen MuJoCo frames (EGL, or OSMesa), tuned for CPU rendering, from a good camera per suite.

On Mesa's llvmpipe the defaults cost most of the frame: 4x multisampling, shadow maps from each
light and planar reflections. Dropping them (and tessellating primitives a little coarser) takes
hammer-v3 at 320x240 from about 11 to 50-60 frames per second on two idle cores; drawing
textured materials in their texture's mean colour (`flat_textures`, the default) saves another
quarter of the frame. What is left is geometry: Meta-World's Sawyer arm alone has 67k mesh
triangles over 47k vertices, about as many as a 320x240 frame has pixels, and llvmpipe transforms
every vertex of every mesh in each frame. `simplify_meshes` (the default, `mesh_cells`) clusters
each mesh's vertices on a grid for drawing, which takes the arm to 10k triangles and halves the
frame time with no difference visible at dashboard sizes. The pictures stay clear enough for a
dashboard.
"""

from __future__ import annotations

import ctypes.util
import os
import sys
from dataclasses import dataclass
from typing import Any

import numpy as np

from cac_explain.rendering.errors import RenderingError

DEFAULT_WIDTH = 320
DEFAULT_HEIGHT = 240
# Grid cells along a mesh's longest side for `simplify_meshes`: at 20 the Sawyer's meshes keep
# 15 % of their triangles and look the same at 320x240 (mean difference 1.2 of 255, 0.8 % of
# pixels visibly different, at thin edges); at 16 gaps start to show on the arm.
DEFAULT_MESH_CELLS = 20
FREE_CAMERA = "free"
"""`camera=FREE_CAMERA`: MuJoCo's default free camera (the model's centre, 1.5 extents away)."""


@dataclass(frozen=True)
class CameraPose:
    """A free (orbiting) camera: what it looks at, from how far, from which direction (degrees)."""

    lookat: tuple[float, float, float]
    distance: float
    azimuth: float
    elevation: float

    def position(self) -> np.ndarray:
        """The camera's world position, as MuJoCo places a free camera."""
        azimuth, elevation = np.radians(self.azimuth), np.radians(self.elevation)
        forward = np.array(
            [
                np.cos(elevation) * np.cos(azimuth),
                np.cos(elevation) * np.sin(azimuth),
                np.sin(elevation),
            ]
        )
        return np.asarray(self.lookat) - self.distance * forward


# Meta-World's named 'corner*' cameras render upside down (the suite flips its own frames), so the
# default is a free camera, looked at frame by frame: the arm on the left, the object it handles
# in front, the goal (hammer-v3: the nail box) behind, all on the table.
METAWORLD_CAMERA = CameraPose(lookat=(0.05, 0.6, 0.12), distance=1.4, azimuth=140.0, elevation=-30)


def use_offscreen_gl() -> str:
    """Choose the headless GL backend before mujoco is imported; returns the one in effect.

    An explicit MUJOCO_GL wins. Otherwise EGL where libEGL exists, else OSMesa. PyOpenGL fixes
    its platform at import, so once mujoco is imported the choice is final for the process.
    """
    if "MUJOCO_GL" not in os.environ and "mujoco" not in sys.modules:
        has_egl = ctypes.util.find_library("EGL") is not None
        has_osmesa = ctypes.util.find_library("OSMesa") is not None
        os.environ["MUJOCO_GL"] = "osmesa" if has_osmesa and not has_egl else "egl"
    backend = os.environ.get("MUJOCO_GL", "egl")
    if backend in ("egl", "osmesa"):
        os.environ.setdefault("PYOPENGL_PLATFORM", backend)
    return backend


def default_camera(suite: str) -> str | CameraPose | None:
    """The camera a suite's frames use by default: a CameraPose (free camera), a model camera
    name, or None for a free camera that follows the model's root body."""
    if suite == "metaworld":
        return METAWORLD_CAMERA
    return None


class FrameRenderer:
    """Renders RGB frames of one model from one camera; use it from the thread that made it.

    `camera`: None for the suite's default, `"free"` for MuJoCo's default free camera, or the
    name of a camera in the model. The model's visual quality settings (with `flat_textures`
    its textured materials' colours, with `mesh_cells` its meshes: `simplify_meshes`) are changed
    in place (see the module docstring), so give it a model that only this renderer draws.
    """

    def __init__(
        self,
        model: Any,
        *,
        suite: str,
        width: int = DEFAULT_WIDTH,
        height: int = DEFAULT_HEIGHT,
        camera: str | None = None,
        flat_textures: bool = True,
        mesh_cells: int | None = DEFAULT_MESH_CELLS,
    ) -> None:
        use_offscreen_gl()
        import mujoco

        if width <= 0 or height <= 0:
            raise ValueError(f"frame size must be positive, got {width}x{height}")
        self.width, self.height = width, height
        self._model = model
        self._camera = self._make_camera(model, suite, camera)
        # Read by mjr_makeContext, i.e. they must be set before the Renderer exists.
        model.vis.quality.offsamples = 0
        model.vis.quality.numslices = min(int(model.vis.quality.numslices), 12)
        model.vis.quality.numstacks = min(int(model.vis.quality.numstacks), 8)
        model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), width)
        model.vis.global_.offheight = max(int(model.vis.global_.offheight), height)
        if mesh_cells is not None:
            simplify_meshes(model, mesh_cells)
        self._options = mujoco.MjvOption()
        if flat_textures:
            flat_colours = [material_rgba(model, material) for material in range(model.nmat)]
            for material, rgba in enumerate(flat_colours):
                model.mat_rgba[material] = rgba
            self._options.flags[mujoco.mjtVisFlag.mjVIS_TEXTURE] = 0
        try:
            self._renderer = mujoco.Renderer(model, height=height, width=width)
        except Exception as error:  # EGL/OSMesa failures come as several unrelated types
            raise RenderingError(
                f"off-screen rendering with MUJOCO_GL={os.environ.get('MUJOCO_GL')} failed "
                f"({type(error).__name__}: {error}); try MUJOCO_GL=osmesa"
            ) from error
        flags = self._renderer.scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0

    @property
    def camera(self) -> Any:
        """The `mujoco.MjvCamera` (a free camera; one with `trackbodyid > 0` follows that body) or
        the id of the model camera the frames are drawn from."""
        return self._camera

    def render(self, data: Any, out: np.ndarray | None = None) -> np.ndarray:
        """The frame of `data`'s current state, (height, width, 3) uint8, top row first."""
        self._follow(data)
        self._renderer.update_scene(data, camera=self._camera, scene_option=self._options)
        return self._renderer.render(out=out)

    def render_segmentation(self, data: Any) -> np.ndarray:
        """(height, width) geom id per pixel (-1 for background), from the same camera."""
        self._renderer.enable_segmentation_rendering()
        try:
            self._follow(data)
            self._renderer.update_scene(data, camera=self._camera, scene_option=self._options)
            segmentation = self._renderer.render()
        finally:
            self._renderer.disable_segmentation_rendering()
        import mujoco

        geom_ids = segmentation[..., 0].copy()
        geom_ids[segmentation[..., 1] != mujoco.mjtObj.mjOBJ_GEOM] = -1
        return geom_ids

    def _follow(self, data: Any) -> None:
        """Centre a following free camera on its body's centre of mass in this state."""
        camera = self._camera
        if not isinstance(camera, int) and camera.trackbodyid > 0:
            camera.lookat[:] = data.subtree_com[camera.trackbodyid]

    def close(self) -> None:
        # Freed explicitly: left to the garbage collector at interpreter exit, the EGL context
        # is released after EGL itself and prints errors.
        self._renderer.close()

    def __enter__(self) -> FrameRenderer:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()

    @staticmethod
    def _make_camera(model: Any, suite: str, camera: str | None) -> Any:
        import mujoco

        choice: str | CameraPose | None = default_camera(suite) if camera is None else camera
        if isinstance(choice, str) and choice != FREE_CAMERA:
            camera_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, choice)
            if camera_id < 0:
                names = [model.camera(i).name for i in range(model.ncam)]
                raise ValueError(
                    f"no camera {choice!r} in the model; cameras: {names}, or {FREE_CAMERA!r}"
                )
            return camera_id
        free = mujoco.MjvCamera()
        mujoco.mjv_defaultFreeCamera(model, free)
        if isinstance(choice, CameraPose):
            free.lookat[:] = choice.lookat
            free.distance = choice.distance
            free.azimuth = choice.azimuth
            free.elevation = choice.elevation
        elif choice is None and _root_moves(model):
            # Locomotion bodies leave a fixed view: follow the root from the side, at a distance
            # set by the body's own size (the model's extent includes a floor tens of metres wide).
            # MuJoCo's own tracking camera eases towards the body from frame to frame, which a
            # replay that may jump between frames cannot use; `render` sets the lookat instead.
            free.trackbodyid = 1
            free.distance = 3.0 * _body_extent(model)
            free.azimuth, free.elevation = 90.0, -20.0
        return free


def simplify_meshes(model: Any, cells: int = DEFAULT_MESH_CELLS) -> tuple[int, int]:
    """Simplify every mesh of `model` in place for drawing, by vertex clustering: a grid of
    `cells` cells along the mesh's longest side, one vertex kept per occupied cell, triangles
    mapped onto the kept vertices (each moved to its cell's mean), collapsed and repeated ones
    dropped. Returns the triangle count (before, after).

    Only what the renderer reads changes (the first rows of each mesh's vertex and face blocks and
    their counts, before `mujoco.Renderer` uploads them); collision uses the convex hulls and the
    inertia was computed at compile time, so physics is untouched, but a simplified model is for
    drawing only.
    """
    if cells < 2:
        raise ValueError(f"mesh cells must be at least 2, got {cells}")
    before = int(model.mesh_facenum.sum())
    has_texcoords = model.mesh_facetexcoord.size > 0
    for mesh in range(model.nmesh):
        vertex_start, n_vertices = int(model.mesh_vertadr[mesh]), int(model.mesh_vertnum[mesh])
        face_start, n_faces = int(model.mesh_faceadr[mesh]), int(model.mesh_facenum[mesh])
        if n_faces == 0:
            continue
        vertices = model.mesh_vert[vertex_start : vertex_start + n_vertices].copy()
        face_rows = slice(face_start, face_start + n_faces)
        faces = model.mesh_face[face_rows].astype(np.int64)
        low = vertices.min(axis=0)
        cell = max(float((vertices.max(axis=0) - low).max()), 1e-12) / cells
        grid = np.floor((vertices - low) / cell).astype(np.int64)
        _, first, cluster = np.unique(grid, axis=0, return_index=True, return_inverse=True)
        merged = first[cluster.reshape(-1)][faces]  # each corner moved to its cell's vertex
        kept = (
            (merged[:, 0] != merged[:, 1])
            & (merged[:, 1] != merged[:, 2])
            & (merged[:, 0] != merged[:, 2])
        )
        _, unique = np.unique(np.sort(merged[kept], axis=1), axis=0, return_index=True)
        rows = np.flatnonzero(kept)[np.sort(unique)]
        used = np.unique(merged[rows])
        renumber = np.zeros(n_vertices, dtype=np.int64)
        renumber[used] = np.arange(used.size)
        # Each kept vertex moves to the mean of its cell: closer to the surface than any one
        # of the cell's vertices.
        cells_of_used = cluster.reshape(-1)[used]
        sums = np.zeros((first.size, 3))
        np.add.at(sums, cluster.reshape(-1), vertices)
        counts = np.bincount(cluster.reshape(-1), minlength=first.size)[:, None]
        model.mesh_vert[vertex_start : vertex_start + used.size] = (sums / counts)[cells_of_used]
        model.mesh_vertnum[mesh] = used.size
        # Normals and texture coordinates are indexed per face corner: keep the kept faces' own.
        normals = model.mesh_facenormal[face_rows][rows]
        texcoords = model.mesh_facetexcoord[face_rows][rows] if has_texcoords else None
        new_rows = slice(face_start, face_start + rows.size)
        model.mesh_face[new_rows] = renumber[merged[rows]]
        model.mesh_facenormal[new_rows] = normals
        if texcoords is not None:
            model.mesh_facetexcoord[new_rows] = texcoords
        model.mesh_facenum[mesh] = rows.size
    return before, int(model.mesh_facenum.sum())


def material_rgba(model: Any, material: int) -> np.ndarray:
    """A material's colour with its RGB texture averaged in: rgba times the mean texel."""
    import mujoco

    rgba = model.mat_rgba[material].astype(float).copy()
    texture = int(model.mat_texid[material, int(mujoco.mjtTextureRole.mjTEXROLE_RGB)])
    if texture >= 0:
        start = int(model.tex_adr[texture])
        channels = int(model.tex_nchannel[texture])
        size = int(model.tex_width[texture]) * int(model.tex_height[texture]) * channels
        texels = model.tex_data[start : start + size].reshape(-1, channels)
        rgba[: min(3, channels)] *= texels[:, :3].mean(axis=0) / 255.0
    return np.clip(rgba, 0, 1)


def _root_moves(model: Any) -> bool:
    """Whether body 1 (the first body under the world) has joints, i.e. can leave the view."""
    return model.nbody > 1 and int(model.body_jntnum[1]) > 0


def _body_extent(model: Any) -> float:
    """Radius of the geoms that are not part of the world body, around the root's centre of
    mass, at the model's initial pose."""
    import mujoco

    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    moving = model.geom_bodyid != 0
    if not moving.any():
        return float(model.stat.extent)
    offsets = np.linalg.norm(data.geom_xpos[moving] - data.subtree_com[1], axis=1)
    return float(np.max(offsets + model.geom_rbound[moving]))


def camera_key(camera: str | None) -> str:
    """The part of a frames directory's name that says which camera drew it."""
    if camera is None:
        return "default"
    if not camera or not all(c.isalnum() or c in "-_" for c in camera):
        raise ValueError(f"camera names are letters, digits, '-' and '_'; got {camera!r}")
    return camera
