"""The 3D view through the dashboard's own port: Viser's client page and its websocket.

Viser serves its client page and its websocket on a port of its own (on 127.0.0.1 here), which a
researcher who forwards only the dashboard's port (``ssh -L 8000:127.0.0.1:8000``) cannot reach.
The page's iframe loads ``/viser/`` from this server instead: the client page of the installed
viser package. That client opens its websocket at its own page's address without the trailing
slash (viser's ``client/src/App.tsx``, ``getDefaultServerFromUrl``), ``ws://<host>:<port>/viser``,
which this router relays, message for message, to the Viser server.
"""

from __future__ import annotations

import asyncio
import contextlib
import importlib.resources
from pathlib import Path

import websockets
from fastapi import APIRouter, HTTPException, WebSocket
from fastapi.responses import FileResponse
from starlette.websockets import WebSocketDisconnect, WebSocketState
from websockets.asyncio.client import ClientConnection, connect

from cac_explain.server.deps import Scenes

router = APIRouter(tags=["scene"])

VISER_PAGE = "/viser/"
# Viser's own limit for one message (scene meshes, renders): 50 MB.
MAX_MESSAGE_BYTES = 50 * 1024 * 1024
# A websocket close code for "try again later": the scene starts with the first pose request.
TRY_AGAIN_LATER = 1013


def viser_client_page() -> Path:
    """The client page the installed viser package serves (one file with its scripts inlined)."""
    return Path(str(importlib.resources.files("viser") / "client" / "build" / "index.html"))


@router.get(VISER_PAGE, include_in_schema=False)
def viser_page() -> FileResponse:
    page = viser_client_page()
    if not page.is_file():
        raise HTTPException(404, f"the installed viser package has no client page ({page})")
    return FileResponse(page, media_type="text/html", headers={"Cache-Control": "no-cache"})


@router.websocket(VISER_PAGE.rstrip("/"))
async def viser_socket(websocket: WebSocket, scenes: Scenes) -> None:
    port = scenes.viser_port
    if port is None:
        # Accepted, then closed with a reason: a handshake refused outright says nothing.
        await websocket.accept()
        await websocket.close(
            TRY_AGAIN_LATER, "no 3D scene yet: POST /api/runs/{id}/scenes/{step}/viser/{frame}"
        )
        return
    # The client offers its version as a subprotocol; Viser accepts only its own version.
    offered = websocket.headers.get("sec-websocket-protocol", "")
    subprotocols = [p.strip() for p in offered.split(",") if p.strip()]
    try:
        upstream = await connect(
            f"ws://127.0.0.1:{port}/",
            subprotocols=subprotocols or None,  # type: ignore[arg-type]
            max_size=MAX_MESSAGE_BYTES,
            compression=None,
            open_timeout=10,
        )
    except (OSError, TimeoutError, websockets.InvalidHandshake) as error:
        await websocket.accept()
        await websocket.close(1011, f"the 3D scene is not reachable: {error}"[:120])
        return
    async with upstream:
        await websocket.accept(subprotocol=upstream.subprotocol)
        await _relay(websocket, upstream)


async def _relay(page: WebSocket, upstream: ClientConnection) -> None:
    """Both directions until either side closes; then the other is closed too."""

    async def to_page() -> None:
        async for message in upstream:
            if isinstance(message, bytes):
                await page.send_bytes(message)
            else:
                await page.send_text(message)

    async def to_upstream() -> None:
        while True:
            message = await page.receive()
            if message["type"] == "websocket.disconnect":
                return
            if message.get("bytes") is not None:
                await upstream.send(message["bytes"])
            elif message.get("text") is not None:
                await upstream.send(message["text"])

    tasks = [asyncio.create_task(to_page()), asyncio.create_task(to_upstream())]
    _, pending = await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
    for task in pending:
        task.cancel()
    # Either side going away ends the relay; how it went away is not an error of ours.
    await asyncio.gather(*tasks, return_exceptions=True)
    if page.client_state == WebSocketState.CONNECTED:
        with contextlib.suppress(RuntimeError, WebSocketDisconnect):
            await page.close()
