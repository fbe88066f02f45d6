"""The scene of a checkpoint: recorded rollouts, off-screen MuJoCo frames, the Viser 3D scene.

cache = RolloutCache(run_path)
step = cache.nearest_step(stage_step)          # a checkpoint step
cache.render(step)                             # records and renders what is missing (seconds)
jpeg = cache.frame_jpeg(step, 0)               # from the cache (sub-millisecond)
worker = RenderWorker(); job = worker.submit(run_path, step); worker.job_status(job)
scene = SceneServer(); scene.show(run_path, step); scene.set_frame(10)   # viser at scene.url

Importing this package picks the headless GL backend (EGL, else OSMesa) unless MUJOCO_GL is set;
mujoco and torch are imported only when something is recorded or rendered.
"""

from cac_explain.rendering.offscreen import use_offscreen_gl

use_offscreen_gl()

from cac_explain.rendering.cache import RolloutCache  # noqa: E402
from cac_explain.rendering.errors import (  # noqa: E402
    CorruptRolloutError,
    FrameIndexError,
    NotRenderedError,
    RenderingError,
    UnknownJobError,
    UnsafePathError,
)
from cac_explain.rendering.offscreen import (  # noqa: E402
    DEFAULT_HEIGHT,
    DEFAULT_WIDTH,
    FREE_CAMERA,
    CameraPose,
    FrameRenderer,
)
from cac_explain.rendering.rollout import Rollout, record_rollout  # noqa: E402
from cac_explain.rendering.scene import SceneServer  # noqa: E402
from cac_explain.rendering.worker import RenderWorker  # noqa: E402
from cac_explain.runs.errors import NoCheckpointError  # noqa: E402

__all__ = [
    "DEFAULT_HEIGHT",
    "DEFAULT_WIDTH",
    "FREE_CAMERA",
    "CameraPose",
    "CorruptRolloutError",
    "FrameIndexError",
    "FrameRenderer",
    "NoCheckpointError",
    "NotRenderedError",
    "RenderWorker",
    "RenderingError",
    "Rollout",
    "RolloutCache",
    "SceneServer",
    "UnknownJobError",
    "UnsafePathError",
    "record_rollout",
]
