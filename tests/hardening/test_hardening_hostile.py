"""Hostile input to a real `cac-explain serve`: traversal in every path and query parameter,
symlinks that leave the run, unknown ids, and damaged run files. Never a 5xx, never a byte from
outside the run, always a message, and the server answers the next request.

tests/server/test_server_api.py already checks plain `..` and `%2F` in a run id and under
/static, and that odd numbers get a 4xx; this adds the encodings, every parameter, and files.
"""

from __future__ import annotations

import shutil
from collections.abc import Iterator
from pathlib import Path

import pytest
from hardening_support import (
    RENDERED_CHECKPOINT,
    SMALL_CHECKPOINTS,
    write_small_run,
)
from support.server import Response, Server

from cac_explain.runs.layout import ROLLOUTS_DIR, policy_path

SECRET = b"TOP-SECRET: a file outside every served run"
RUN_ID = "served"

# What an attacker puts where a parameter goes: dot segments, absolute paths, percent- and
# double-encoded separators, backslashes, NUL, and an over-long name.
HOSTILE_VALUES = [
    "..",
    "../..",
    "../../secret.txt",
    "/etc/passwd",
    "%2e%2e",
    "%2e%2e%2f%2e%2e%2fsecret.txt",
    "..%2f..%2fsecret.txt",
    "%252e%252e%252fsecret.txt",
    "..%5c..%5csecret.txt",
    "..\\..\\secret.txt",
    "%00",
    "0%00",
    "served%00",
    "%2fetc%2fpasswd",
    "C:%5cWindows",
    "x" * 5000,
]
# Every parameterised route, with {name} where the hostile value goes in turn.
ROUTES = [
    ("GET", "/api/runs/{run_id}"),
    ("GET", "/api/runs/{run_id}/timeline"),
    ("GET", "/api/runs/{run_id}/metrics"),
    ("GET", "/api/runs/{run_id}/checkpoints"),
    ("GET", "/api/runs/{run_id}/stages"),
    ("GET", "/api/runs/{run_id}/intervals/{step}"),
    ("GET", "/api/runs/{run_id}/intervals/{step}?top={top}"),
    ("GET", "/api/runs/{run_id}/scenes/{step}"),
    ("POST", "/api/runs/{run_id}/scenes/{step}/render"),
    ("GET", "/api/runs/{run_id}/scenes/{step}/rollout"),
    ("GET", "/api/runs/{run_id}/scenes/{step}/frames/{index}"),
    ("POST", "/api/runs/{run_id}/scenes/{step}/viser/{index}"),
    ("GET", "/static/{file}"),
]
# Legitimate values for the parameters a case leaves alone: a hostile value meets real ones.
DEFAULTS = {"run_id": RUN_ID, "step": "0", "top": "3", "index": "0", "file": "app.js"}


def _targets() -> list[tuple[str, str]]:
    cases = []
    for method, template in ROUTES:
        for name in DEFAULTS:
            if f"{{{name}}}" not in template:
                continue
            for value in HOSTILE_VALUES:
                values = {**DEFAULTS, name: value}
                cases.append((method, template.format(**values)))
    return cases


@pytest.fixture(scope="module")
def hostile_server(tmp_path_factory: pytest.TempPathFactory, small_run: Path) -> Iterator[dict]:
    """A copy of the small run in which three things point outside it: frame 1 of the rendered
    rollout, the whole rollout folder of checkpoint 1, and the policy file of checkpoint 2."""
    root = tmp_path_factory.mktemp("hostile")
    secret = root / "secret.txt"
    secret.write_bytes(SECRET)
    run = root / "runs" / RUN_ID
    shutil.copytree(small_run, run, symlinks=True)

    rollouts = run / ROLLOUTS_DIR
    (rendered,) = rollouts.iterdir()
    (frames,) = (p for p in rendered.iterdir() if p.is_dir())
    (frames / "000001.jpg").unlink()
    (frames / "000001.jpg").symlink_to(secret)

    outside_rollout = root / "outside-rollout"
    shutil.copytree(rendered, outside_rollout)
    (outside_rollout / frames.name / "000000.jpg").write_bytes(SECRET)
    (rollouts / rendered.name.replace("000000000", "000000001")).symlink_to(outside_rollout)

    policy_path(run, SMALL_CHECKPOINTS[2]).unlink()
    policy_path(run, SMALL_CHECKPOINTS[2]).symlink_to(secret)

    with Server(run) as server:
        yield {"server": server, "frames": frames}


def _assert_refused(reply: Response, target: str) -> None:
    assert reply.status < 500, (target, reply.status, reply.body[:300])
    assert SECRET not in reply.body, target
    if reply.status in (404, 422):
        assert reply.detail, target  # a message a person can act on


@pytest.mark.parametrize(("method", "target"), _targets())
def test_hostile_parameters_are_refused_with_a_message(hostile_server, method, target):
    server: Server = hostile_server["server"]
    reply = server.request(method, target)
    _assert_refused(reply, target)
    # A hostile value never selects data: only the untouched routes' own defaults could.
    assert reply.status in (400, 404, 405, 409, 422) or "/static/" not in target, target


def test_raw_nul_and_backslash_bytes_in_the_request_line(hostile_server):
    server: Server = hostile_server["server"]
    for target in (
        b"/api/runs/served\x00/timeline",
        b"/api/runs/..\\..\\secret.txt",
        b"/static/..\\..\\secret.txt",
        b"/static/\x00",
        b"/../../secret.txt",
        b"//etc/passwd",
        b"http://127.0.0.1/../secret.txt",
    ):
        reply = server.get(target)
        assert reply.status in (400, 404, 422), (target, reply.status)
        assert SECRET not in reply.body
    assert server.get("/api/runs").status == 200  # still up


def test_a_frame_symlinked_out_of_the_run_is_not_served(hostile_server):
    server: Server = hostile_server["server"]
    step = RENDERED_CHECKPOINT
    assert server.get(f"/api/runs/{RUN_ID}/scenes/{step}/frames/0").status == 200
    reply = server.get(f"/api/runs/{RUN_ID}/scenes/{step}/frames/1")
    assert reply.status == 404 and SECRET not in reply.body
    assert "outside" in reply.detail


def test_a_rollout_folder_symlinked_out_of_the_run_is_not_served(hostile_server):
    server: Server = hostile_server["server"]
    step = SMALL_CHECKPOINTS[1]
    for suffix in ("", "/rollout", "/frames/0"):
        reply = server.get(f"/api/runs/{RUN_ID}/scenes/{step}{suffix}")
        assert reply.status < 500 and SECRET not in reply.body, suffix
    assert server.get(f"/api/runs/{RUN_ID}/scenes/{step}/frames/0").status == 404


def test_a_policy_symlinked_out_of_the_run_is_listed_but_its_bytes_never_sent(hostile_server):
    server: Server = hostile_server["server"]
    step = SMALL_CHECKPOINTS[2]
    assert {"step": step} in server.get(f"/api/runs/{RUN_ID}/checkpoints").json()
    for suffix in ("", "/rollout", "/frames/0"):
        reply = server.get(f"/api/runs/{RUN_ID}/scenes/{step}{suffix}")
        assert reply.status < 500 and SECRET not in reply.body, suffix


@pytest.mark.parametrize(
    ("method", "target", "status", "words"),
    [
        (
            "GET",
            f"/api/runs/{RUN_ID}/scenes/7",
            404,
            "no checkpoint at step 7; checkpoints: 0, 1, 2",
        ),
        ("POST", f"/api/runs/{RUN_ID}/scenes/7/render", 404, "no checkpoint at step 7"),
        ("GET", f"/api/runs/{RUN_ID}/scenes/7/frames/0", 404, "no checkpoint at step 7"),
        ("GET", f"/api/runs/{RUN_ID}/scenes/0/frames/3", 404, "outside 0..2"),
        ("GET", f"/api/runs/{RUN_ID}/scenes/0/frames/99999999", 422, "less than or equal"),
        ("POST", f"/api/runs/{RUN_ID}/scenes/7/viser/0", 404, "no checkpoint at step 7"),
        ("GET", "/api/runs/other/scenes/0", 404, f"no run 'other' on this server (runs: {RUN_ID})"),
        ("GET", f"/api/runs/{RUN_ID}/intervals/20", 404, "the nearest is 19"),
        ("DELETE", f"/api/runs/{RUN_ID}", 405, "Method Not Allowed"),
    ],
)
def test_unknown_ids_get_a_404_or_422_that_says_what_exists(
    hostile_server, method, target, status, words
):
    reply = hostile_server["server"].request(method, target)
    assert reply.status == status, reply.body
    assert words in reply.detail


# -------------------------------------------------------------------------- damaged run files


def _damaged_runs(folder: Path, good: Path) -> dict[str, str]:
    """Copies of a good run, each damaged one way; returns run name -> "readable" or
    "unreadable" (whether the server can still list it)."""

    def copy(name: str) -> Path:
        target = folder / name
        shutil.copytree(good, target, ignore=shutil.ignore_patterns(ROLLOUTS_DIR))
        return target

    kinds: dict[str, str] = {"intact": "readable"}
    copy("intact")
    for name, content in {
        "run-json-empty": b"",
        "run-json-truncated": (good / "run.json").read_bytes()[:120],
        "run-json-garbage": bytes(range(256)) * 4,
        "run-json-a-list": b"[1, 2, 3]",
        "run-json-wrong-types": b'{"format_version": 1, "task_id": 5, "algo": null, '
        b'"config": [], "action_names": "abc", "observation_names": {"o": 1}}',
        "run-json-future-version": (good / "run.json")
        .read_bytes()
        .replace(b'"format_version": 1', b'"format_version": 99'),
    }.items():
        (copy(name) / "run.json").write_bytes(content)
        kinds[name] = "unreadable"

    timeline = (good / "timeline.jsonl").read_bytes().splitlines(keepends=True)
    evaluations = (good / "eval.jsonl").read_bytes().splitlines(keepends=True)
    for name, files in {
        "streams-empty": {"timeline.jsonl": b"", "eval.jsonl": b"", "train.jsonl": b""},
        "streams-missing": {"timeline.jsonl": None, "eval.jsonl": None, "train.jsonl": None},
        "timeline-truncated": {"timeline.jsonl": b"".join(timeline)[:-700]},
        "timeline-garbage-lines": {
            "timeline.jsonl": timeline[0]
            + b"\xff\xfe{not json\n"
            + b"\x00" * 300
            + b"\n"
            # valid JSON, the right weights, every other field of a wrong type
            + b'{"step": 5, "weights": '
            + b"[1, 1, 1, 1], "
            b'"applied": "maybe", "fallback_reason": 5, "n_samples": "x", "method": {}, '
            b'"action_coefficients": [1, 1, 1, 1], "observation_coefficients": null}\n'
            + timeline[-1]
        },
        "eval-wrong-types": {
            "eval.jsonl": evaluations[0]
            + b'{"step": 15, "mean_return": "high", "success_rate": [1], '
            b'"reward_components": [1, 2]}\n'
            + b'{"step": 17, "mean_return": 1.0, "reward_components": {"grasp_success": "x"}}\n'
        },
        "train-garbage": {"train.jsonl": b"\x89PNG\r\n\x1a\n" * 50},
    }.items():
        run = copy(name)
        for file, content in files.items():
            if content is None:
                (run / file).unlink()
            else:
                (run / file).write_bytes(content)
        kinds[name] = "readable"

    for name, content in {
        "checkpoint-empty": b"",
        "checkpoint-garbage": b"\x80\x04\x95garbage, a pickle's opening bytes" * 10,
        "checkpoint-truncated": policy_path(good, 1).read_bytes()[:100],
    }.items():
        policy_path(copy(name), 1).write_bytes(content)
        kinds[name] = "readable"
    (copy("checkpoints-a-file") / "checkpoints").rename(folder / "checkpoints-a-file" / "x")
    (folder / "checkpoints-a-file" / "checkpoints").write_bytes(b"not a folder")
    kinds["checkpoints-a-file"] = "readable"
    return kinds


@pytest.fixture(scope="module")
def damaged_folder(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, str]]:
    good = write_small_run(tmp_path_factory.mktemp("good") / "good")
    folder = tmp_path_factory.mktemp("damaged")
    return folder, _damaged_runs(folder, good)


def test_damaged_runs_are_listed_or_named_and_the_server_stays_up(damaged_folder, start_server):
    folder, kinds = damaged_folder
    server = start_server(folder)
    listed = {summary["name"]: summary for summary in server.get("/api/runs").json()}
    assert set(listed) == {name for name, kind in kinds.items() if kind == "readable"}
    for name, kind in kinds.items():
        if kind == "unreadable":
            # Named on stderr with the reason, since it has no id to report it under.
            assert any(name in line and "skipping" in line for line in server.stderr_lines), name

    for name, summary in listed.items():
        run = f"/api/runs/{summary['id']}"
        for suffix in ("", "/timeline", "/metrics", "/checkpoints", "/stages", "/exports"):
            reply = server.get(run + suffix)
            assert reply.status == 200, (name, suffix, reply.status, reply.body[:500])
            reply.json()
        for step in (0, 1, 5, 15, 19):
            for suffix in (f"/intervals/{step}", f"/scenes/{step}", f"/scenes/{step}/rollout"):
                reply = server.get(run + suffix)
                assert reply.status < 500, (name, suffix, reply.status, reply.body[:500])
    detail = server.get(f"/api/runs/{listed['timeline-garbage-lines']['id']}").json()
    assert len(detail["warnings"]) == 2 and "timeline.jsonl:2" in detail["warnings"][0]
    assert server.get("/api/runs").status == 200
    assert server.process.poll() is None
