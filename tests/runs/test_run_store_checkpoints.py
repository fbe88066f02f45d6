"""Run store: safetensors checkpoints, damaged files, and resume."""

import json
import pickle
from functools import partial

import numpy as np
import pytest
import torch
from support.runs import METAWORLD_ACTIONS, create_run

from cac_explain.runs import (
    CorruptCheckpointError,
    RunWriter,
    StepOrderError,
    open_run,
)

new_writer = partial(create_run, observation_names=["hand x", "hand y"])


def policy_tensors(seed=0):
    generator = torch.Generator().manual_seed(seed)
    return {
        "trunk.0.weight": torch.randn(32, 2, generator=generator),
        "trunk.0.bias": torch.randn(32, generator=generator),
        "mean.weight": torch.randn(4, 32, generator=generator).t(),  # not contiguous
        "steps": torch.tensor([7], dtype=torch.int64),
    }


def test_policy_checkpoint_round_trip_with_metadata(tmp_path):
    tensors = policy_tensors()
    with new_writer(tmp_path / "run") as writer:
        path = writer.save_policy(5000, tensors, {"network": {"hidden": [32, 32]}})
    assert path.name == "policy-000005000.safetensors"
    run = open_run(tmp_path / "run")
    assert run.checkpoints == [(5000, path)]
    loaded, metadata = run.load_policy_tensors(5000)
    assert loaded.keys() == tensors.keys()
    for name, tensor in tensors.items():
        assert torch.equal(loaded[name], tensor)
    assert metadata["step"] == 5000 and metadata["algo"] == "cac"
    assert metadata["task_id"] == "metaworld/hammer-v3" and metadata["dtype"] == "float32"
    assert (metadata["action_dim"], metadata["observation_dim"]) == (4, 2)
    assert metadata["action_names"] == METAWORLD_ACTIONS
    assert metadata["network"] == {"hidden": [32, 32]}


def test_an_fp16_policy_keeps_integer_tensors_and_halves_the_file(tmp_path):
    tensors = {**policy_tensors(), "hidden.weight": torch.randn(128, 128)}
    with new_writer(tmp_path / "run") as writer:
        full = writer.save_policy(1, tensors)
        half = writer.save_policy(2, tensors, dtype=torch.float16)
    loaded, metadata = open_run(tmp_path / "run").load_policy_tensors(2)
    assert metadata["dtype"] == "float16" and loaded["trunk.0.bias"].dtype == torch.float16
    assert loaded["steps"].dtype == torch.int64
    torch.testing.assert_close(
        loaded["mean.weight"].float(), tensors["mean.weight"], atol=2e-3, rtol=1e-3
    )
    assert half.stat().st_size < 0.6 * full.stat().st_size


def test_tensors_sharing_memory_are_saved_apart(tmp_path):
    weight = torch.randn(8)
    with new_writer(tmp_path / "run") as writer:
        writer.save_resume_state(1, {"critic": weight, "target": weight, "view": weight[:4]})
    _, state = RunWriter.resume(tmp_path / "run")
    assert torch.equal(state.tensors["target"], weight) and torch.equal(
        state.tensors["view"], weight[:4]
    )


def test_a_contradicting_header_key_or_an_older_policy_step_is_refused(tmp_path):
    with new_writer(tmp_path / "run") as writer:
        with pytest.raises(ValueError, match="contradicts"):
            writer.save_policy(10, policy_tensors(), {"algo": "sac"})
        writer.save_policy(10, policy_tensors())
        with pytest.raises(StepOrderError):
            writer.save_policy(10, policy_tensors())


def test_nearest_checkpoint(tmp_path):
    with new_writer(tmp_path / "run") as writer:
        for step in (1000, 2000, 4000):
            writer.save_policy(step, policy_tensors())
    run = open_run(tmp_path / "run")
    nearest = {step: run.nearest_checkpoint(step)[0] for step in (0, 1500, 2900, 3000, 9000)}
    assert nearest == {0: 1000, 1500: 1000, 2900: 2000, 3000: 2000, 9000: 4000}
    with pytest.raises(LookupError, match="no policy checkpoint at step 3000"):
        run.load_policy_tensors(3000)


def damaged_files(good: bytes) -> dict[str, bytes]:
    return {
        "zero-byte": b"",
        "truncated": good[: len(good) // 2],
        "header only": good[:12],
        "garbage": bytes(range(256)) * 4,
        "json": b'{"not": "safetensors"}',
    }


@pytest.mark.parametrize("damage", list(damaged_files(b"x" * 64)))
def test_a_damaged_policy_checkpoint_names_its_file(tmp_path, damage):
    with new_writer(tmp_path / "run") as writer:
        path = writer.save_policy(100, policy_tensors())
    path.write_bytes(damaged_files(path.read_bytes())[damage])
    run = open_run(tmp_path / "run")
    with pytest.raises(CorruptCheckpointError, match=r"policy-000000100\.safetensors") as caught:
        run.load_policy_tensors(100)
    assert caught.value.file == path


class CreatesMarkerWhenUnpickled:
    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


@pytest.mark.parametrize("container", ["pickle", "torch.save"])
def test_a_pickle_in_a_checkpoint_is_rejected_and_never_run(tmp_path, container):
    marker = tmp_path / "unpickled"
    payload = {"trunk.0.weight": CreatesMarkerWhenUnpickled(marker)}
    with new_writer(tmp_path / "run") as writer:
        path = writer.save_policy(100, policy_tensors())
    if container == "pickle":
        path.write_bytes(pickle.dumps(payload))
    else:
        torch.save(payload, path)
    with pytest.raises(CorruptCheckpointError):
        open_run(tmp_path / "run").load_policy_tensors(100)
    assert not marker.exists()


def write_training(writer, steps, state_every):
    """A fake trainer: timeline/eval/train records, policies and resume states at each step."""
    for step in steps:
        writer.append_timeline({"step": step, "weights": [1.0, 1.0, 1.0, 1.0]})
        writer.append_eval({"step": step, "mean_return": float(step)})
        writer.append_train({"step": step, "alpha": 0.1})
        writer.save_policy(step, policy_tensors(step))
        if step % state_every == 0:
            rng = np.random.default_rng(step)
            writer.save_resume_state(
                step,
                {"critic": torch.full((3,), float(step)), "rng": torch.get_rng_state()},
                {"env_steps": step, "numpy_rng": rng.bit_generator.state},
            )


def test_resume_truncates_every_stream_and_the_later_policies(tmp_path):
    run_dir = tmp_path / "run"
    with new_writer(run_dir) as writer:
        write_training(writer, range(100, 1100, 100), state_every=400)  # states at 400, 800
    # a crash in the middle of an append and of a save leaves these behind:
    with (run_dir / "timeline.jsonl").open("a") as handle:
        handle.write('{"step": 1100, "wei')
    (run_dir / "checkpoints" / ".policy-000001100.safetensors.tmp-99").write_bytes(b"half")
    (run_dir / "resume" / "state-000001100.safetensors").write_bytes(b"no marker yet")

    writer, state = RunWriter.resume(run_dir)
    assert state.step == 800 and state.extra["env_steps"] == 800
    assert torch.equal(state.tensors["critic"], torch.full((3,), 800.0))
    assert state.tensors["rng"].dtype == torch.uint8
    torch.set_rng_state(state.tensors["rng"])
    restored = np.random.default_rng()
    restored.bit_generator.state = state.extra["numpy_rng"]
    assert restored.random() == np.random.default_rng(800).random()

    run = open_run(run_dir, strict=True)
    for stream in ("timeline", "eval", "train"):
        assert [r["step"] for r in run.records(stream)] == list(range(100, 900, 100))
    assert [step for step, _ in run.checkpoints] == list(range(100, 900, 100))
    assert sorted(p.name for p in (run_dir / "resume").iterdir()) == [
        "state-000000800.json",
        "state-000000800.safetensors",
    ]
    assert not list((run_dir / "checkpoints").glob(".*"))

    with pytest.raises(StepOrderError):
        writer.append_train({"step": 800})
    write_training(writer, range(900, 1300, 100), state_every=400)
    writer.close()
    run.refresh()  # the reader notices the streams were replaced, then reads on
    assert [r["step"] for r in run.records("timeline")] == list(range(100, 1300, 100))
    assert run.warnings == []


def test_only_the_newest_resume_states_are_kept(tmp_path):
    with new_writer(tmp_path / "run", keep_resume_states=2) as writer:
        for step in (1, 2, 3):
            writer.save_resume_state(step, {"x": torch.zeros(2)}, {"step": step})
        with pytest.raises(StepOrderError):
            writer.save_resume_state(3, {"x": torch.zeros(2)})
    names = sorted(p.name for p in (tmp_path / "run" / "resume").iterdir())
    assert names == [f"state-00000000{s}.{ext}" for s in (2, 3) for ext in ("json", "safetensors")]


def test_resume_falls_back_to_an_older_state_when_the_newest_is_damaged(tmp_path):
    run_dir = tmp_path / "run"
    with new_writer(run_dir, keep_resume_states=2) as writer:
        write_training(writer, (1, 2), state_every=1)
    (run_dir / "resume" / "state-000000002.safetensors").write_bytes(b"")
    writer, state = RunWriter.resume(run_dir)
    writer.close()
    assert state.step == 1
    assert [r["step"] for r in open_run(run_dir).records("eval")] == [1]


def test_resume_with_only_damaged_states_raises(tmp_path):
    run_dir = tmp_path / "run"
    with new_writer(run_dir) as writer:
        write_training(writer, (1,), state_every=1)
    (run_dir / "resume" / "state-000000001.json").write_text("{")
    with pytest.raises(CorruptCheckpointError, match=r"state-000000001\.json"):
        RunWriter.resume(run_dir)


def test_resume_before_any_state_starts_the_run_over(tmp_path):
    run_dir = tmp_path / "run"
    with new_writer(run_dir) as writer:
        write_training(writer, (1, 2), state_every=10)
    writer, state = RunWriter.resume(run_dir)
    assert state is None
    writer.append_timeline({"step": 1, "weights": [1.0, 1.0, 1.0, 1.0]})
    writer.close()
    run = open_run(run_dir)
    assert [r["step"] for r in run.records("timeline")] == [1]
    assert run.records("eval") == [] and run.checkpoints == []
    assert json.loads((run_dir / "run.json").read_text())["algo"] == "cac"
