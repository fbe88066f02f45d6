"""The interventional check of a checkpoint: perturb one action dimension at a time and set the
effects beside that stage's causal weights (docs/intervention.md)."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Query
from fastapi.responses import RedirectResponse

from cac_explain.server.deps import MAX_STEP, Entry, Interventions
from cac_explain.server.http import NOT_FOUND, checkpoint_step
from cac_explain.server.intervention_service import CheckKey, InterventionService
from cac_explain.server.models import InterventionJob
from cac_explain.server.registry import ServedRun

router = APIRouter(prefix="/api/runs/{run_id}/interventions", tags=["interventions"])

Step = Annotated[int, Query(ge=0, le=MAX_STEP, description="a policy checkpoint's step")]
Episodes = Annotated[
    int | None,
    Query(
        ge=1,
        le=20,
        description="paired episodes per dimension (default: those of a check stored in the run "
        "at this step, as `cac-explain stage-checks` stores them, else 5)",
    ),
]
DEFAULT_EPISODES = 5
NoiseScale = Annotated[
    float, Query(ge=0, le=10, description="noise in units of the policy's own std")
]
MaxSteps = Annotated[
    int | None, Query(ge=1, le=1000, description="cut episodes short (default: the task's)")
]
Seed = Annotated[int, Query(ge=0, le=2**31 - 1, description="seed of the perturbation noise")]


def _key(
    interventions: InterventionService,
    entry: ServedRun,
    step: int,
    episodes: int | None,
    noise_scale: float,
    max_steps: int | None,
    seed: int,
) -> CheckKey:
    from cac_explain.explain.stage_checks import STAGE_CHECK_EPISODES

    checkpoint = checkpoint_step(entry, step)
    if episodes is None:
        stored = CheckKey(
            entry.path, checkpoint, STAGE_CHECK_EPISODES, noise_scale, max_steps, seed
        )
        episodes = STAGE_CHECK_EPISODES if interventions.get(stored) else DEFAULT_EPISODES
    return CheckKey(entry.path, checkpoint, episodes, noise_scale, max_steps, seed)


def _view(entry: Entry, key: CheckKey, job: dict[str, Any] | None) -> InterventionJob:
    fields = job or {"state": "not_started", "progress": 0.0}
    return InterventionJob(
        run_id=entry.id,
        step=key.step,
        episodes=key.episodes,
        noise_scale=key.noise_scale,
        max_episode_steps=key.max_episode_steps,
        seed=key.seed,
        state=fields["state"],
        progress=fields["progress"],
        detail=fields.get("detail"),
        ahead=fields.get("ahead"),
        error=fields.get("error"),
        result=fields.get("result"),
    )


@router.post(
    "",
    status_code=202,
    response_model=InterventionJob,
    responses=NOT_FOUND,
    summary="start the interventional check of a checkpoint (or get the one already started)",
)
def start_check(
    interventions: Interventions,
    entry: Entry,
    step: Step,
    episodes: Episodes = None,
    noise_scale: NoiseScale = 1.0,
    max_steps: MaxSteps = None,
    seed: Seed = 0,
) -> InterventionJob:
    key = _key(interventions, entry, step, episodes, noise_scale, max_steps, seed)
    return _view(entry, key, interventions.submit(key))


@router.get(
    "",
    response_model=InterventionJob,
    responses=NOT_FOUND,
    summary="the state of a check (not_started until POSTed) and, once done, its effects "
    "beside the stage's weights",
)
def get_check(
    interventions: Interventions,
    entry: Entry,
    step: Step,
    episodes: Episodes = None,
    noise_scale: NoiseScale = 1.0,
    max_steps: MaxSteps = None,
    seed: Seed = 0,
) -> InterventionJob:
    key = _key(interventions, entry, step, episodes, noise_scale, max_steps, seed)
    # A check nobody started is a state ("not_started"), not a missing resource.
    return _view(entry, key, interventions.get(key))


@router.get("/stages", include_in_schema=False)
def stage_checks_moved(entry: Entry) -> RedirectResponse:
    """The stage checks' old address (they are a resource of the run, not one check)."""
    return RedirectResponse(f"/api/runs/{entry.id}/stage-checks", status_code=308)
