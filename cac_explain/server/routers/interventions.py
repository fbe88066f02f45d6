"""The interventional check of a checkpoint: perturb one action dimension at a time and set the
effects beside that stage's causal weights (docs/intervention.md)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, HTTPException, Query, Request

from cac_explain.server.deps import MAX_STEP, Entry
from cac_explain.server.interventions import CheckJob, CheckKey, InterventionService
from cac_explain.server.models import ErrorMessage, InterventionJob
from cac_explain.server.routers.scene import _checkpoint

router = APIRouter(prefix="/api/runs/{run_id}/interventions", tags=["interventions"])

ERRORS = {404: {"model": ErrorMessage}}
Step = Annotated[int, Query(ge=0, le=MAX_STEP, description="a policy checkpoint's step")]
Episodes = Annotated[int, Query(ge=1, le=20, description="paired episodes per dimension")]
NoiseScale = Annotated[
    float, Query(ge=0, le=10, description="noise in units of the policy's own std")
]
MaxSteps = Annotated[
    int | None, Query(ge=1, le=1000, description="cut episodes short (default: the task's)")
]
Seed = Annotated[int, Query(ge=0, le=2**31 - 1, description="seed of the perturbation noise")]


def _service(request: Request) -> InterventionService:
    return request.app.state.interventions


def _view(entry: Entry, job: CheckJob) -> InterventionJob:
    key = job.key
    return InterventionJob(
        run_id=entry.id,
        step=key.step,
        episodes=key.episodes,
        noise_scale=key.noise_scale,
        max_episode_steps=key.max_episode_steps,
        seed=key.seed,
        state=job.state,
        error=job.error,
        result=job.result,
    )


@router.post(
    "",
    status_code=202,
    response_model=InterventionJob,
    responses=ERRORS,
    summary="start the interventional check of a checkpoint (or get the one already started)",
)
def start_check(
    request: Request,
    entry: Entry,
    step: Step,
    episodes: Episodes = 5,
    noise_scale: NoiseScale = 1.0,
    max_steps: MaxSteps = None,
    seed: Seed = 0,
) -> InterventionJob:
    key = CheckKey(entry.path, _checkpoint(entry, step), episodes, noise_scale, max_steps, seed)
    return _view(entry, _service(request).submit(key))


@router.get(
    "",
    response_model=InterventionJob,
    responses=ERRORS,
    summary="the state of a check and, once done, its effects beside the stage's weights",
)
def get_check(
    request: Request,
    entry: Entry,
    step: Step,
    episodes: Episodes = 5,
    noise_scale: NoiseScale = 1.0,
    max_steps: MaxSteps = None,
    seed: Seed = 0,
) -> InterventionJob:
    key = CheckKey(entry.path, _checkpoint(entry, step), episodes, noise_scale, max_steps, seed)
    job = _service(request).get(key)
    if job is None:
        raise HTTPException(404, f"no check of step {step} with these settings was started; "
                            "POST to this URL to start one")  # fmt: skip
    return _view(entry, job)
