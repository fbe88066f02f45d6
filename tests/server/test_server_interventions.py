"""The interventional check through the API of a real server: start, poll, result, errors."""

import json
import time

import pytest
from support.server import Server


def wait_done(server, path, timeout=180):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        job = server.get(path).json()
        if job["state"] in ("done", "failed"):
            return job
        time.sleep(0.3)
    raise AssertionError(f"the check at {path} did not finish in {timeout} s")


def test_a_check_runs_in_the_background_and_sets_effects_beside_the_weights(server, trained_run):
    path = "/api/runs/reach-cac/interventions?step=400&episodes=2&max_steps=25"
    before = server.get(path)  # not started yet: a state, not a missing resource
    assert before.status == 200 and before.json()["state"] == "not_started"
    started = server.post(path)
    assert started.status == 202 and started.json()["state"] in ("queued", "running", "done")
    assert server.post(path).json()["step"] == 400  # asking again joins the same job
    job = wait_done(server, path)
    assert job["state"] == "done", job["error"]
    assert job["progress"] == 1.0 and job["detail"] == "10 of 10 rollouts"  # 2 x (1 + 4)
    result = job["result"]
    assert result["action_names"][-1] == "gripper effort"
    assert len(result["return_effects"]) == len(result["weights"]) == 4
    assert result["timeline_step"] == 400 and result["settings"]["episodes"] == 2
    for (low, high), effect in zip(result["return_ci"], result["return_effects"], strict=True):
        assert low <= effect <= high
    assert "run_path" not in result
    # Stored in the run, as `cac-explain stage-checks` stores its checks: a server started
    # afterwards answers it at once.
    (stored,) = [p for p in (trained_run / "checks").iterdir() if "-000000400-ep2-" in p.name]
    assert json.loads(stored.read_text())["return_effects"] == result["return_effects"]
    with Server(trained_run) as restarted:
        again = restarted.get(path).json()
    assert again["state"] == "done" and again["detail"] == "stored in the run"
    assert again["result"]["return_effects"] == result["return_effects"]

    zero = "/api/runs/reach-cac/interventions?step=200&episodes=1&max_steps=10&noise_scale=0"
    server.post(zero)
    job = wait_done(server, zero)
    assert job["state"] == "done" and job["result"]["return_effects"] == [0.0] * 4


@pytest.mark.parametrize(
    ("path", "status", "says"),
    [
        ("/api/runs/reach-cac/interventions?step=300", 404, "checkpoints: 200, 400"),
        ("/api/runs/reach-cac/interventions?step=400&episodes=0", 422, ""),
        ("/api/runs/reach-cac/interventions?step=400&noise_scale=-1", 422, ""),
        ("/api/runs/nope/interventions?step=400", 404, "no run"),
        ("/api/runs/reach-cac/interventions", 422, ""),
    ],
)
def test_bad_requests_are_clear(server, path, status, says):
    reply = server.post(path)
    assert reply.status == status, reply.body
    assert says in json.dumps(reply.json())


def test_the_schema_shows_the_results_shape():
    from cac_explain.explain.intervention import InterventionResult, InterventionSettings
    from cac_explain.server import create_app

    schema = create_app([]).openapi()
    components = schema["components"]["schemas"]

    def named(reference):
        return components[reference["$ref"].rsplit("/", 1)[-1]]

    route = schema["paths"]["/api/runs/{run_id}/interventions"]
    for method, status in (("get", "200"), ("post", "202")):
        job = named(route[method]["responses"][status]["content"]["application/json"]["schema"])
        result, null = job["properties"]["result"]["anyOf"]
        assert null == {"type": "null"} and named(result) == components["InterventionResult"]
    fields = components["InterventionResult"]["properties"]
    assert set(fields) == set(InterventionResult.model_fields) and "run_path" not in fields
    assert "(A, K)" in fields["perturbed_returns"]["description"]
    assert set(named(fields["settings"])["properties"]) == set(InterventionSettings.model_fields)
