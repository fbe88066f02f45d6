"""`cac-explain tasks`: the table and its JSON form, fast because nothing is built."""

from __future__ import annotations

import argparse
import json
import time

import pytest

from cac_explain.cli import tasks


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    parser = argparse.ArgumentParser(prog="cac-explain")
    tasks.register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(argv)
    assert args.handler(args) == 0
    return capsys.readouterr().out


def test_table_lists_every_suite(capsys: pytest.CaptureFixture[str]) -> None:
    started = time.perf_counter()
    out = _run(["tasks"], capsys)
    assert time.perf_counter() - started < 2.0
    header = out.splitlines()[0].split()
    assert header[:6] == ["id", "suite", "obs", "act", "success", "reward"]
    hammer = next(line for line in out.splitlines() if line.startswith("metaworld/hammer-v3 "))
    assert hammer.split()[1:6] == ["metaworld", "39", "4", "yes", "dense"]
    assert "gripper effort" in hammer
    for prefix in ("dmc/cheetah-run", "gym/HalfCheetah-v5", "robotics/FetchPush-v4"):
        assert f"\n{prefix} " in out


def test_json_has_the_documented_fields(capsys: pytest.CaptureFixture[str]) -> None:
    rows = json.loads(_run(["tasks", "--json"], capsys))
    by_id = {row["id"]: row for row in rows}
    assert set(by_id["metaworld/hammer-v3-sparse"]) == {
        "id", "suite", "observation_dim", "action_dim", "action_names", "has_success",
        "reward_type", "max_episode_steps",
    }  # fmt: skip
    assert by_id["metaworld/hammer-v3-sparse"]["reward_type"] == "sparse"
    assert by_id["dmc/cheetah-run"]["has_success"] is False
    assert by_id["robotics/FetchReach-v4"]["action_dim"] == 4


def test_suite_filter(capsys: pytest.CaptureFixture[str]) -> None:
    rows = json.loads(_run(["tasks", "--json", "--suite", "dmc"], capsys))
    assert rows and {row["suite"] for row in rows} == {"dmc"}


def test_an_unknown_suite_is_refused_naming_the_suites(capsys: pytest.CaptureFixture[str]) -> None:
    parser = argparse.ArgumentParser(prog="cac-explain")
    tasks.register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["tasks", "--suite", "nope"])
    assert args.handler(args) == 2
    captured = capsys.readouterr()
    assert not captured.out
    assert captured.err == (
        "cac-explain tasks: no suite 'nope'; the suites are metaworld, dmc, gym, robotics, panda\n"
    )
