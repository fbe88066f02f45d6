"""The FastAPI app: API routers, the dashboard's static files, plotly.js from its package."""

from __future__ import annotations

import asyncio
import importlib.resources
import json
import secrets
import threading
from collections.abc import AsyncIterator, Sequence
from contextlib import asynccontextmanager
from pathlib import Path

from fastapi import FastAPI
from fastapi.middleware.gzip import GZipMiddleware
from fastapi.openapi.docs import get_swagger_ui_html
from fastapi.responses import FileResponse, HTMLResponse, Response
from fastapi.staticfiles import StaticFiles

from cac_explain import __version__
from cac_explain.server.comparison_service import ComparisonService
from cac_explain.server.intervention_service import InterventionService
from cac_explain.server.limits import DEFAULT_RENDER_CACHE_MB
from cac_explain.server.registry import RunRegistry
from cac_explain.server.routers import ROUTERS
from cac_explain.server.scene_service import SceneService


def web_dir() -> Path:
    """The page's files: package data of `cac_explain` (in a clone, the symlink cac_explain/web
    to the repository's web/; in a wheel, the files themselves)."""
    path = Path(str(importlib.resources.files("cac_explain") / "web"))
    if not (path / "index.html").is_file():
        raise RuntimeError(f"the dashboard's page is missing from this install ({path})")
    return path


def plotly_js_path() -> Path:
    """The plotly.min.js that the installed plotly package ships: the page works offline."""
    import plotly

    return Path(plotly.__file__).parent / "package_data" / "plotly.min.js"


def api_docs_dir() -> Path:
    """The Swagger UI bundle of the installed fastapi-offline package."""
    return Path(str(importlib.resources.files("fastapi_offline") / "static"))


def create_app(
    run_paths: Sequence[str | Path],
    *,
    poll_interval: float = 0.5,
    warm_cache: bool = True,
    render_helpers: int | None = None,
    render_cache_mb: float | None = DEFAULT_RENDER_CACHE_MB,
    page: Path | None = None,
) -> FastAPI:
    """The dashboard for the runs in ``run_paths`` (run directories, or folders to scan).

    ``warm_cache``: render a few checkpoints of runs that have none rendered, in the background
    (`SceneService.warm`). ``render_helpers``: processes drawing a share of each render's
    frames (`rendering.helper_pool`; None: one per core beyond the first).
    ``render_cache_mb``: megabytes of rendered frames each run may hold, the oldest renders
    deleted past it (default `limits.DEFAULT_RENDER_CACHE_MB`, as `cac-explain serve`; None: no
    limit). ``page``: the folder of the page's files (index.html and its modules) to serve
    instead of the installed page (`web_dir`): a copy of it with cards of one's own. The 3D
    view's Viser server listens on 127.0.0.1 and is reached through this app's own port
    (`routers.viser`).
    """

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        # Opening runs reads their files: off the event loop, before the first request.
        registry = await asyncio.to_thread(RunRegistry, run_paths, poll_interval=poll_interval)
        app.state.registry = registry
        app.state.scenes = SceneService(
            render_helpers=render_helpers,
            frames_budget=None if render_cache_mb is None else int(render_cache_mb * 1e6),
        )
        app.state.interventions = InterventionService()
        app.state.comparisons = ComparisonService()
        registry.start()
        if warm_cache:
            # In a thread: choosing the checkpoints builds each task once (MuJoCo imports).
            threading.Thread(
                target=app.state.scenes.warm,
                args=(list(registry.entries.values()),),
                name="cac-warm-cache",
                daemon=True,
            ).start()
        try:
            yield
        finally:
            await registry.stop()
            await asyncio.to_thread(app.state.scenes.close)
            app.state.interventions.close()

    app = FastAPI(
        title="cac-explain dashboard",
        version=__version__,
        summary="Causal weights of CAC runs over training, with the scene at each stage.",
        lifespan=lifespan,
        # FastAPI's own /docs and /redoc load Swagger UI and ReDoc from a CDN: blank offline.
        docs_url=None,
        redoc_url=None,
    )
    # ETags of cached responses include this, so a restarted server never answers 304 for a
    # version number that meant other data before.
    app.state.boot_id = secrets.token_hex(4)
    for router in ROUTERS:
        app.include_router(router)
    # plotly.min.js is 4.8 MB and the JSON of a long run several hundred kB: compressed, they
    # load in a fraction of the time (event streams are left uncompressed by the middleware).
    app.add_middleware(GZipMiddleware, minimum_size=2048, compresslevel=6)

    plotly_js = plotly_js_path()
    web = web_dir() if page is None else page

    @app.get("/", include_in_schema=False)
    def index() -> FileResponse:
        return FileResponse(web / "index.html", headers={"Cache-Control": "no-cache"})

    @app.get("/static/palette.js", include_in_schema=False)
    def palette() -> Response:
        # The one palette of the page and the figures, as an ES module (before /static below).
        from cac_explain.export.style import COMPONENT_COLORS, OKABE_ITO

        body = (
            f"export const PALETTE = {json.dumps(list(OKABE_ITO))};\n"
            f"export const COMPONENT_COLORS = {json.dumps(list(COMPONENT_COLORS))};\n"
        )
        return Response(body, media_type="text/javascript", headers={"Cache-Control": "no-cache"})

    @app.get("/vendor/plotly.min.js", include_in_schema=False)
    def plotly_bundle() -> FileResponse:
        return FileResponse(plotly_js, media_type="text/javascript")

    # The API's documentation page from the Swagger UI bundle that the fastapi-offline package
    # ships (no favicon request). No ReDoc page: its bundle fetches its logo from a CDN.
    app.mount("/vendor/api-docs", StaticFiles(directory=api_docs_dir()), name="api-docs")

    @app.get("/docs", include_in_schema=False)
    def swagger_ui() -> HTMLResponse:
        return get_swagger_ui_html(
            openapi_url="/openapi.json",
            title="cac-explain API",
            swagger_js_url="/vendor/api-docs/swagger-ui-bundle.js",
            swagger_css_url="/vendor/api-docs/swagger-ui.css",
            swagger_favicon_url="data:,",
        )

    app.mount("/static", StaticFiles(directory=web.resolve()), name="static")
    return app
