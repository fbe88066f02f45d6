"""Server-sent events: the page learns that a run grew without polling every endpoint."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator

from fastapi import APIRouter, Request
from fastapi.responses import StreamingResponse

from cac_explain.server.deps import Registry
from cac_explain.server.models import RunEvent
from cac_explain.server.registry import RunRegistry

router = APIRouter(prefix="/api", tags=["events"])

# Comments this often keep proxies from closing the stream and let us notice a gone client.
HEARTBEAT_SECONDS = 15.0


def _format(event: RunEvent) -> str:
    return f"event: {event.kind}\ndata: {event.model_dump_json()}\n\n"


async def _stream(request: Request, registry: RunRegistry) -> AsyncIterator[str]:
    queue = registry.subscribe()
    try:
        # EventSource reconnects on its own; a 'runs' event first tells a reconnected page to
        # fetch what it missed while it was away.
        yield "retry: 2000\n\n" + _format(RunEvent(kind="runs"))
        while not registry.closed.is_set():
            try:
                event = await asyncio.wait_for(queue.get(), timeout=HEARTBEAT_SECONDS)
            except asyncio.TimeoutError:
                if await request.is_disconnected():
                    return
                yield ": heartbeat\n\n"
                continue
            yield _format(event)
    finally:
        registry.unsubscribe(queue)


@router.get(
    "/events",
    response_class=StreamingResponse,
    summary="text/event-stream of RunEvent: 'run' when a run grew, 'runs' when runs joined",
    responses={200: {"content": {"text/event-stream": {}}, "model": RunEvent}},
)
async def events(request: Request, registry: Registry) -> StreamingResponse:
    return StreamingResponse(
        _stream(request, registry),
        media_type="text/event-stream",
        headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"},
    )
