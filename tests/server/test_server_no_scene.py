"""A run whose task has no physics to replay (gym/Pendulum-v1) says so up front: no render job
per checkpoint that can only fail."""

from __future__ import annotations

from support.runs import tiny_pendulum_config

from cac_explain.training import Trainer


def test_a_task_without_a_simulator_has_no_scene_and_says_why(tmp_path, start_server):
    Trainer(tiny_pendulum_config(), tmp_path / "pendulum").run()
    server = start_server(tmp_path / "pendulum")
    scene = server.get("/api/runs/pendulum/scenes/300").json()
    assert scene["available"] is False
    assert "gym/Pendulum-v1 runs on no physics simulator" in scene["reason"]
    render = server.post("/api/runs/pendulum/scenes/300/render")
    assert render.status == 409 and "no physics simulator" in render.json()["detail"]
    # Nothing was queued: the scene still has no job.
    assert server.get("/api/runs/pendulum/scenes/300").json().get("job") is None
    # The rest of the run serves as usual; the exploration says SAC does not apply its weights.
    exploration = server.get("/api/runs/pendulum/exploration").json()
    assert exploration["algo"] == "sac" and exploration["weights_applied"] is False


def test_the_3d_views_websocket_before_any_scene_says_when_to_come_back(tmp_path, start_server):
    import asyncio

    import pytest
    import websockets

    Trainer(tiny_pendulum_config(), tmp_path / "pendulum").run()
    server = start_server(tmp_path / "pendulum")
    page = server.get("/viser/")
    assert page.status == 200 and page.headers["content-type"].startswith("text/html")

    async def connect() -> websockets.ConnectionClosed:
        url = server.url.replace("http://", "ws://") + "/viser"
        async with websockets.connect(url, open_timeout=10) as socket:
            with pytest.raises(websockets.ConnectionClosed) as closed:
                await socket.recv()
        return closed.value

    closed = asyncio.run(connect())
    assert closed.rcvd is not None and closed.rcvd.code == 1013
    assert "POST /api/runs/{id}/scenes/{step}/viser/{frame}" in closed.rcvd.reason
