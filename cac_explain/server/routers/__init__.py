"""One router per resource of the dashboard API, and the one list of them the app includes (in
this order: a new resource is a module here and its place in `ROUTERS`)."""

from __future__ import annotations

from cac_explain.server.routers import (
    checkpoints,
    compare,
    events,
    exports,
    groups,
    interventions,
    metrics,
    runs,
    scene,
    stage_checks,
    terms,
    timeline,
    viser,
)

ROUTERS = (
    runs.router,
    timeline.router,
    metrics.router,
    terms.router,
    checkpoints.router,
    scene.router,
    exports.router,
    compare.router,
    groups.router,
    interventions.router,
    stage_checks.router,
    events.router,
    viser.router,
)
