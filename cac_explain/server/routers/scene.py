"""The scene at a checkpoint: rollout status and background rendering, per-step data, frames."""

from __future__ import annotations

import contextlib
from typing import Annotated

from fastapi import APIRouter, HTTPException, Path, Response

from cac_explain.server.deps import MAX_STEP, Entry, Scenes
from cac_explain.server.http import (
    NOT_FOUND_OR_CONFLICT,
    checkpoint_step,
    rendering_errors,
    require_known_task,
)
from cac_explain.server.models import (
    RenderJob,
    RolloutData,
    SceneStatus,
    ViserScene,
)
from cac_explain.server.registry import ServedRun
from cac_explain.server.routers.viser import VISER_PAGE
from cac_explain.server.scene_service import RenderingUnavailable, SceneService

router = APIRouter(prefix="/api/runs/{run_id}/scenes/{step}", tags=["scene"])

ERRORS = NOT_FOUND_OR_CONFLICT
CheckpointStep = Annotated[int, Path(ge=0, le=MAX_STEP, description="a policy checkpoint's step")]
FrameIndex = Annotated[int, Path(ge=0, le=10**7, description="frame number, from 0")]


def _status(service: SceneService, entry: ServedRun, step: int) -> SceneStatus:
    reason = service.why_no_scene(entry.run.task_id)
    if reason is not None:
        return SceneStatus(available=False, reason=reason, checkpoint_step=step)
    try:
        with service.cache(entry.path) as cache, rendering_errors():
            status = cache.status(step)
    except RenderingUnavailable as error:
        return SceneStatus(available=False, reason=str(error), checkpoint_step=step)
    job = None
    if not status["rendered"]:
        found = service.worker().find_job(entry.path, step)
        if found is not None:
            fields = ("id", "state", "progress", "phase", "ahead", "error")
            job = RenderJob(**{key: found[key] for key in fields})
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
        reset_seed=summary.get("reset_seed"),
        policy_dtype=summary.get("policy_dtype"),
        job=job,
    )


@router.get("", response_model=SceneStatus, responses=ERRORS, summary="what is cached, and jobs")
def get_scene(scenes: Scenes, entry: Entry, step: CheckpointStep) -> SceneStatus:
    return _status(scenes, entry, checkpoint_step(entry, step))


@router.post(
    "/render",
    response_model=SceneStatus,
    status_code=202,
    responses=ERRORS,
    summary="record and render the checkpoint's rollout in the background (returns at once)",
)
def render_scene(scenes: Scenes, entry: Entry, step: CheckpointStep) -> SceneStatus:
    service = scenes
    step = checkpoint_step(entry, step)
    require_known_task(entry)
    reason = service.why_no_scene(entry.run.task_id)
    if reason is not None:
        raise HTTPException(409, reason)
    try:
        service.worker().submit(entry.path, step)
    except RenderingUnavailable as error:
        raise HTTPException(409, str(error)) from error
    return _status(service, entry, step)


@router.post(
    "/cancel",
    response_model=SceneStatus,
    responses=ERRORS,
    summary="drop the checkpoint's render (the page moved past it): a queued one at once, one "
    "rendering at its next block of frames; asking again renders it",
)
def cancel_scene(scenes: Scenes, entry: Entry, step: CheckpointStep) -> SceneStatus:
    step = checkpoint_step(entry, step)
    if scenes.why_no_scene(entry.run.task_id) is None:
        with contextlib.suppress(RenderingUnavailable):
            worker = scenes.worker()
            if (job := worker.find_job(entry.path, step)) is not None:
                worker.cancel(job["id"])
    return _status(scenes, entry, step)


@router.get(
    "/rollout",
    response_model=RolloutData,
    responses=ERRORS,
    summary="per-step actions, reward and progress signals of the recorded rollout",
)
def get_rollout(scenes: Scenes, entry: Entry, step: CheckpointStep) -> RolloutData:
    step = checkpoint_step(entry, step)
    try:
        with scenes.cache(entry.path) as cache, rendering_errors():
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
def get_frame(scenes: Scenes, entry: Entry, step: CheckpointStep, index: FrameIndex) -> Response:
    step = checkpoint_step(entry, step)
    try:
        with scenes.cache(entry.path) as cache, rendering_errors():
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
    scenes: Scenes, entry: Entry, step: CheckpointStep, index: FrameIndex
) -> ViserScene:
    service = scenes
    step = checkpoint_step(entry, step)
    if not _status(service, entry, step).recorded:
        raise HTTPException(409, f"the rollout of step {step} is not recorded yet; POST render")
    try:
        with rendering_errors():
            frame = service.show_in_viser(entry.path, step, index)
    except RenderingUnavailable as error:
        raise HTTPException(404, str(error)) from error
    return ViserScene(page=VISER_PAGE, checkpoint_step=step, frame=frame)
