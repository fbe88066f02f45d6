"""The scene at a checkpoint: rollout status and background rendering, per-step data, frames."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Annotated

from fastapi import APIRouter, HTTPException, Path, Request, Response

from cac_explain.server.deps import MAX_STEP, Entry
from cac_explain.server.models import (
    ErrorMessage,
    RenderJob,
    RolloutData,
    SceneStatus,
    ViserScene,
)
from cac_explain.server.scenes import RenderingUnavailable, SceneService
from cac_explain.server.state import RunEntry

router = APIRouter(prefix="/api/runs/{run_id}/scenes/{step}", tags=["scene"])

ERRORS = {404: {"model": ErrorMessage}, 409: {"model": ErrorMessage}}
CheckpointStep = Annotated[int, Path(ge=0, le=MAX_STEP, description="a policy checkpoint's step")]
FrameIndex = Annotated[int, Path(ge=0, le=10**7, description="frame number, from 0")]


def _service(request: Request) -> SceneService:
    return request.app.state.scenes


def _checkpoint(entry: RunEntry, step: int) -> int:
    steps = entry.snapshot.checkpoint_steps
    if step not in steps:
        hint = f"checkpoints: {', '.join(map(str, steps[:12]))}" if steps else "none yet"
        raise HTTPException(404, f"run {entry.id!r} has no checkpoint at step {step}; {hint}")
    return step


def _unknown_task(task_id: str) -> HTTPException:
    return HTTPException(
        409,
        f"this run was trained on task {task_id!r}, which this install does not have, so its "
        "scenes cannot be recorded or drawn (`cac-explain tasks` lists the tasks it has)",
    )


def _known_task(entry: RunEntry) -> None:
    """Recording and rendering build the run's task: refuse at once, rather than queue a job
    that fails, when this install does not have it."""
    from cac_explain.envs import UnknownTaskError, task_spec

    try:
        task_spec(entry.run.task_id)
    except UnknownTaskError as error:
        raise _unknown_task(error.task_id) from error


@contextmanager
def _rendering_errors() -> Iterator[None]:
    """The rendering package's errors as the statuses its docs name (and 409, never 500, for a
    damaged rollout: rendering it again replaces it, or for a task this install lacks)."""
    from cac_explain.envs import UnknownTaskError
    from cac_explain.rendering import CorruptRolloutError, RenderingError

    try:
        yield
    except CorruptRolloutError as error:
        raise HTTPException(409, f"{error}; render it again to replace it") from error
    except RenderingError as error:
        raise HTTPException(404, str(error)) from error
    except UnknownTaskError as error:
        raise _unknown_task(error.task_id) from error


def _status(service: SceneService, entry: RunEntry, step: int) -> SceneStatus:
    try:
        with service.cache(entry.path) as cache, _rendering_errors():
            status = cache.status(step)
    except RenderingUnavailable as error:
        return SceneStatus(available=False, reason=str(error), checkpoint_step=step)
    job = None
    if not status["rendered"]:
        found = service.worker().find_job(entry.path, step)
        if found is not None:
            job = RenderJob(**{key: found[key] for key in ("id", "state", "progress", "error")})
    summary = status["summary"] or {}
    return SceneStatus(
        available=True,
        reason=None,
        checkpoint_step=step,
        recorded=status["recorded"],
        rendered=status["rendered"],
        n_frames=status["n_frames"],
        width=status["width"],
        height=status["height"],
        episode_return=summary.get("episode_return"),
        succeeded=summary.get("succeeded"),
        job=job,
    )


@router.get("", response_model=SceneStatus, responses=ERRORS, summary="what is cached, and jobs")
def get_scene(request: Request, entry: Entry, step: CheckpointStep) -> SceneStatus:
    return _status(_service(request), entry, _checkpoint(entry, step))


@router.post(
    "/render",
    response_model=SceneStatus,
    status_code=202,
    responses=ERRORS,
    summary="record and render the checkpoint's rollout in the background (returns at once)",
)
def render_scene(request: Request, entry: Entry, step: CheckpointStep) -> SceneStatus:
    service = _service(request)
    step = _checkpoint(entry, step)
    _known_task(entry)
    try:
        service.worker().submit(entry.path, step)
    except RenderingUnavailable as error:
        raise HTTPException(409, str(error)) from error
    return _status(service, entry, step)


@router.get(
    "/rollout",
    response_model=RolloutData,
    responses=ERRORS,
    summary="per-step actions, reward and progress signals of the recorded rollout",
)
def get_rollout(request: Request, entry: Entry, step: CheckpointStep) -> RolloutData:
    step = _checkpoint(entry, step)
    try:
        with _service(request).cache(entry.path) as cache, _rendering_errors():
            rollout = cache.get(step)
    except RenderingUnavailable as error:
        raise HTTPException(404, str(error)) from error
    if rollout is None:
        raise HTTPException(404, f"the rollout of step {step} is not recorded yet; POST render")
    return RolloutData(
        checkpoint_step=step,
        n_frames=rollout.length,
        actions={
            name: rollout.actions[:, i].tolist() for i, name in enumerate(rollout.action_names)
        },
        rewards=rollout.rewards.tolist(),
        reward_components={k: v.tolist() for k, v in sorted(rollout.reward_components.items())},
        success=None if rollout.success is None else rollout.success.tolist(),
    )


@router.get(
    "/frames/{index}",
    response_class=Response,
    responses={**ERRORS, 200: {"content": {"image/jpeg": {}}}},
    summary="one rendered frame as JPEG",
)
def get_frame(request: Request, entry: Entry, step: CheckpointStep, index: FrameIndex) -> Response:
    step = _checkpoint(entry, step)
    try:
        with _service(request).cache(entry.path) as cache, _rendering_errors():
            jpeg = cache.frame_jpeg(step, index)
    except RenderingUnavailable as error:
        raise HTTPException(404, str(error)) from error
    # A checkpoint's rollout is deterministic: the same URL always shows the same frame.
    return Response(jpeg, media_type="image/jpeg", headers={"Cache-Control": "max-age=3600"})


@router.post(
    "/viser/{index}",
    response_model=ViserScene,
    responses=ERRORS,
    summary="pose the embedded Viser 3D scene as this frame of the checkpoint's rollout",
)
def show_in_viser(
    request: Request, entry: Entry, step: CheckpointStep, index: FrameIndex
) -> ViserScene:
    service = _service(request)
    step = _checkpoint(entry, step)
    if not _status(service, entry, step).recorded:
        raise HTTPException(409, f"the rollout of step {step} is not recorded yet; POST render")
    try:
        with _rendering_errors():
            port, frame = service.show_in_viser(entry.path, step, index)
    except RenderingUnavailable as error:
        raise HTTPException(404, str(error)) from error
    return ViserScene(port=port, checkpoint_step=step, frame=frame)
