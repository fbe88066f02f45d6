"""Run store: run.json, the record streams, and reading them (also while they grow)."""

import json
import math
import subprocess
import sys
from functools import partial

import numpy as np
import pytest
from support.runs import METAWORLD_ACTIONS as ACTIONS
from support.runs import create_run

import cac_explain
from cac_explain.runs import (
    CorruptRunError,
    IncompleteRunError,
    InvalidRecordError,
    RunExistsError,
    RunLockedError,
    RunWriter,
    StepOrderError,
    find_runs,
    open_run,
)

OBSERVATIONS = ["hand x", "hand y", "hand z"]
CONFIG = {"hidden": [512, 512], "batch_size": 512, "lr": 3e-4, "causal_interval": 5000}
new_writer = partial(create_run, config=CONFIG, seed=7, observation_names=OBSERVATIONS)


def timeline_record(step, weights=(0.5, 1.5, 1.0, 1.0)):
    return {
        "step": step,
        "weights": list(weights),
        "action_coefficients": [0.1, 0.9, 0.0, -0.2],
        "observation_coefficients": [0.0, 0.3, None],
        "n_samples": 5000,
        "seconds": 0.25,
        "method": "directlingam",
        "reward_as_sink": False,
        "dropped_columns": [5],
        "fallback_reason": None,
        "causal_order": [0, 1, 2, 3],
        "reward_position": 3,
    }


def eval_record(step):
    return {
        "step": step,
        "mean_return": 12.5 + step,
        "success_rate": None,
        "episode_lengths": [500, 500],
        "reward_components": {"grasp": 0.2, "in_place": 0.7},
    }


def train_record(step):
    return {"step": step, "losses": {"actor": -1.0, "critic": 0.5}, "alpha": 0.1, "steps_per_s": 40}


def test_every_record_kind_round_trips(tmp_path):
    with new_writer(tmp_path / "run", sync_every_append=True) as writer:
        for step in (5000, 10000):
            writer.append_timeline(timeline_record(step))
            writer.append_eval(eval_record(step))
            writer.append_train(train_record(step))
    run = open_run(tmp_path / "run")
    assert run.records("timeline") == [timeline_record(5000), timeline_record(10000)]
    assert run.records("eval") == [eval_record(5000), eval_record(10000)]
    assert run.records("train") == [train_record(5000), train_record(10000)]
    assert (run.task_id, run.algo, run.seed, run.config) == (
        "metaworld/hammer-v3",
        "cac",
        7,
        CONFIG,
    )
    assert (run.action_names, run.observation_names) == (ACTIONS, OBSERVATIONS)
    info = json.loads((tmp_path / "run" / "run.json").read_text())
    assert info["format_version"] == 1 and info["created"]
    assert info["versions"]["torch"] and info["versions"]["python"]
    assert "metaworld" in info["versions"] and run.warnings == []


def test_dataframes_spread_dimensions_into_named_columns(tmp_path):
    with new_writer(tmp_path / "run") as writer:
        writer.append_timeline(timeline_record(5000))
        writer.append_timeline(timeline_record(10000, weights=(1, 1, 1, 1)))
        writer.append_eval(eval_record(5000))
        writer.append_train(train_record(5000))
    run = cac_explain.open_run(tmp_path / "run")
    timeline = run.timeline
    assert list(timeline["step"]) == [5000, 10000]
    assert list(timeline["weights[gripper effort]"]) == [1.0, 1.0]
    assert timeline["weights[end-effector dx]"].dtype == np.float64
    assert timeline["action_coefficients[end-effector dy]"].iloc[0] == 0.9
    assert math.isnan(timeline["observation_coefficients[hand z]"].iloc[0])
    assert timeline["method"].iloc[0] == "directlingam"
    assert timeline["causal_order"].iloc[0] == [0, 1, 2, 3]
    assert "weights" not in timeline.columns
    metrics = run.metrics
    assert metrics["reward_components[grasp]"].iloc[0] == 0.2
    assert metrics["episode_lengths"].iloc[0] == [500, 500]
    assert run.train_scalars["losses[critic]"].iloc[0] == 0.5

    long = run.timeline_long()
    assert list(long.columns) == ["step", "dimension", "kind", "weight", "coefficient"]
    assert len(long) == 2 * (len(ACTIONS) + len(OBSERVATIONS))
    gripper = long[(long.step == 5000) & (long.dimension == "gripper effort")].iloc[0]
    assert (gripper.kind, gripper.weight, gripper.coefficient) == ("action", 1.0, -0.2)
    hand_y = long[(long.step == 5000) & (long.dimension == "hand y")].iloc[0]
    assert hand_y.kind == "observation" and math.isnan(hand_y.weight) and hand_y.coefficient == 0.3


def test_training_episodes_are_counted_once_from_the_running_counter(tmp_path):
    """Each record's episode_success is the mean over the episodes that ended since the record
    before; records that end no episode, carry no success or odd values count nothing."""
    writer = new_writer(tmp_path / "run")
    for step, fields in [
        (1000, {"episodes": 4, "episode_success": 0.25}),
        (2000, {"episodes": 4}),  # no episode ended
        (3000, {"episodes": 9, "episode_success": 0.4}),
        (4000, {"loss": 1.0}),  # a record without the counter
        (5000, {"episodes": 10, "episode_success": 2.0}),  # not a rate: skipped
        (6000, {"episodes": 12, "episode_success": 1.0}),
    ]:
        writer.append_train({"step": step, **fields})
    writer.close()
    episodes = open_run(tmp_path / "run").training_episodes()
    assert episodes.to_dict("list") == {
        "step": [1000, 3000, 6000], "episodes": [4, 5, 2], "successes": [1, 2, 2],
    }  # fmt: skip


def test_an_empty_run_has_empty_frames_with_the_weight_columns(tmp_path):
    new_writer(tmp_path / "run").close()
    run = open_run(tmp_path / "run")
    assert run.timeline.empty and "weights[gripper effort]" in run.timeline.columns
    assert run.metrics.empty and run.timeline_long().empty and run.checkpoints == []
    assert run.training_episodes().empty


def test_numpy_values_are_stored_as_plain_json_and_nan_as_null(tmp_path):
    with new_writer(tmp_path / "run") as writer:
        record = timeline_record(np.int64(3))
        record["weights"] = np.array([1.0, 1.0, 1.0, 1.0], dtype=np.float32)
        writer.append_timeline(record)
        writer.append_train({"step": 3, "alpha": np.float32(0.5), "critic_loss": float("nan")})
    line = (tmp_path / "run" / "train.jsonl").read_text()
    assert json.loads(line) == {"step": 3, "alpha": 0.5, "critic_loss": None}
    assert open_run(tmp_path / "run").records("timeline")[0]["weights"] == [1.0] * 4


@pytest.mark.parametrize(
    "bad",
    [
        {"weights": [1.0, 1.0, 1.0, 1.0]},
        {"step": 1.5, "weights": [1.0, 1.0, 1.0, 1.0]},
        {"step": True, "weights": [1.0, 1.0, 1.0, 1.0]},
        {"step": 1, "weights": [1.0, 1.0, 1.0]},
        {"step": 1, "weights": [1.0, float("nan"), 1.0, 1.0]},
        {"step": 1, "weights": [1.0, math.inf, 1.0, 1.0]},
        {"step": 1, "weights": "uniform"},
        {"step": 1, "weights": [1.0] * 4, "observation_coefficients": [0.0]},
    ],
)
def test_malformed_timeline_records_are_refused(tmp_path, bad):
    with new_writer(tmp_path / "run") as writer, pytest.raises(InvalidRecordError):
        writer.append_timeline(bad)
    assert (tmp_path / "run" / "timeline.jsonl").read_bytes() == b""


def test_a_duplicate_or_decreasing_step_is_refused(tmp_path):
    with new_writer(tmp_path / "run") as writer:
        writer.append_eval(eval_record(100))
        with pytest.raises(StepOrderError):
            writer.append_eval(eval_record(100))
        with pytest.raises(StepOrderError):
            writer.append_eval(eval_record(50))
        writer.append_train(train_record(50))  # each stream has its own order
        writer.append_eval(eval_record(101))
        assert writer.last_step("eval") == 101
    assert [r["step"] for r in open_run(tmp_path / "run").records("eval")] == [100, 101]


def test_a_trailing_line_without_newline_is_left_for_later(tmp_path):
    with new_writer(tmp_path / "run") as writer:
        writer.append_eval(eval_record(1))
    stream = tmp_path / "run" / "eval.jsonl"
    whole_line = json.dumps(eval_record(2)) + "\n"
    with stream.open("a") as handle:
        handle.write(whole_line[:20])
    run = open_run(tmp_path / "run", strict=True)
    assert [r["step"] for r in run.records("eval")] == [1] and run.warnings == []
    with stream.open("a") as handle:
        handle.write(whole_line[20:])
    assert run.refresh()
    assert [r["step"] for r in run.records("eval")] == [1, 2]


def write_corrupt_middle_line(run_dir):
    with new_writer(run_dir) as writer:
        writer.append_timeline(timeline_record(1))
    with (run_dir / "timeline.jsonl").open("a") as handle:
        handle.write('{"step": 2, "weights": [1.0, 1\n')
        handle.write(json.dumps(timeline_record(3)) + "\n")


def test_a_corrupt_middle_line_is_skipped_with_a_warning(tmp_path):
    write_corrupt_middle_line(tmp_path / "run")
    run = open_run(tmp_path / "run")
    assert list(run.timeline["step"]) == [1, 3]
    [warning] = run.warnings
    assert warning.file == tmp_path / "run" / "timeline.jsonl" and warning.line == 2
    assert "timeline.jsonl:2:" in str(warning)


def test_strict_reading_raises_on_a_corrupt_middle_line(tmp_path):
    write_corrupt_middle_line(tmp_path / "run")
    with pytest.raises(CorruptRunError, match=r"timeline\.jsonl:2:") as caught:
        open_run(tmp_path / "run", strict=True)
    assert caught.value.line == 2


def test_a_strict_refresh_that_raises_can_be_retried(tmp_path):
    with new_writer(tmp_path / "run") as writer:
        writer.append_timeline(timeline_record(1))
    run = open_run(tmp_path / "run", strict=True)
    stream = tmp_path / "run" / "timeline.jsonl"
    with stream.open("a") as handle:
        handle.write(json.dumps(timeline_record(2)) + "\n" + "not json\n")
    for _ in range(2):
        with pytest.raises(CorruptRunError, match=r"timeline\.jsonl:3:"):
            run.refresh()
        assert [r["step"] for r in run.records("timeline")] == [1]


def test_a_record_out_of_step_order_on_disk_is_reported(tmp_path):
    with new_writer(tmp_path / "run") as writer:
        writer.append_train(train_record(10))
    with (tmp_path / "run" / "train.jsonl").open("a") as handle:
        handle.write(json.dumps(train_record(10)) + "\n")
    run = open_run(tmp_path / "run")
    assert len(run.records("train")) == 1 and "does not increase" in run.warnings[0].reason


def test_refresh_reads_only_what_was_appended(tmp_path):
    writer = new_writer(tmp_path / "run")
    run = open_run(tmp_path / "run")
    assert not run.refresh()
    for step in range(1, 4):
        writer.append_timeline(timeline_record(step))
    assert run.refresh() and list(run.timeline["step"]) == [1, 2, 3]
    first_offset = run._tails["timeline"]._offset
    writer.append_timeline(timeline_record(4))
    assert run.refresh() and list(run.timeline["step"]) == [1, 2, 3, 4]
    assert run._tails["timeline"]._offset > first_offset
    assert not run.refresh()
    writer.close()


def test_creating_a_run_in_a_non_empty_directory_fails(tmp_path):
    new_writer(tmp_path / "run").close()
    with pytest.raises(RunExistsError):
        new_writer(tmp_path / "run")
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("mine")
    with pytest.raises(RunExistsError):
        new_writer(tmp_path / "other")
    (tmp_path / "empty").mkdir()
    new_writer(tmp_path / "empty").close()


def test_a_second_writer_on_a_live_run_is_refused(tmp_path):
    with new_writer(tmp_path / "run"), pytest.raises(RunLockedError):
        RunWriter.resume(tmp_path / "run")


def test_half_written_runs_give_a_clear_error(tmp_path):
    (tmp_path / "no-run-json").mkdir()
    with pytest.raises(IncompleteRunError, match="missing"):
        open_run(tmp_path / "no-run-json")
    (tmp_path / "torn").mkdir()
    (tmp_path / "torn" / "run.json").write_text('{"format_version": 1, "task_')
    with pytest.raises(IncompleteRunError, match="not valid JSON"):
        open_run(tmp_path / "torn")
    with pytest.raises(FileNotFoundError):
        open_run(tmp_path / "nowhere")


def test_find_runs_lists_run_directories_recursively(tmp_path):
    for name in ("a", "group/b", "group/deeper/c"):
        new_writer(tmp_path / name).close()
    (tmp_path / "group" / "not-a-run").mkdir()
    assert find_runs(tmp_path) == [
        tmp_path / "a",
        tmp_path / "group/b",
        tmp_path / "group/deeper/c",
    ]
    assert find_runs(tmp_path / "a") == [tmp_path / "a"]


def test_dimension_names_must_be_unique(tmp_path):
    with pytest.raises(ValueError, match="unique"):
        create_run(tmp_path / "run", action_names=["a", "a"], observation_names=[])


def test_a_fallback_record_may_leave_the_coefficients_out(tmp_path):
    with new_writer(tmp_path / "run") as writer:
        fallback = {"step": 1, "weights": [1.0] * 4, "fallback_reason": "constant reward"}
        writer.append_timeline({**fallback, "observation_coefficients": None})
    timeline = open_run(tmp_path / "run").timeline
    assert timeline["fallback_reason"].iloc[0] == "constant reward"
    assert timeline["weights[gripper effort]"].iloc[0] == 1.0


def test_importing_the_package_does_not_import_the_run_store():
    code = "import sys, cac_explain; print('pandas' in sys.modules, 'torch' in sys.modules)"
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    )
    assert result.stdout.split() == ["False", "False"]
