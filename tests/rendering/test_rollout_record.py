"""Recorded rollouts: deterministic, exactly restorable, safe files with clear errors."""

import json

import numpy as np
import pytest
from rendering_runs import CHECKPOINT_STEPS, RUN_SEED, SHORT, TASK_ID, write_run

from cac_explain.envs import make
from cac_explain.rendering import (
    CorruptRolloutError,
    NoCheckpointError,
    Rollout,
    RolloutCache,
    record_rollout,
)
from cac_explain.rendering.rollout import INFO_FILE, TENSORS_FILE
from cac_explain.training import episode_seed

STEP = CHECKPOINT_STEPS[0]


@pytest.fixture(scope="module")
def rollout(hammer_run):
    return record_rollout(hammer_run, STEP, max_steps=SHORT)


def test_rollout_has_every_per_step_array(rollout):
    assert rollout.task_id == TASK_ID and rollout.checkpoint_step == STEP
    assert rollout.length == SHORT and rollout.truncated is False
    assert rollout.actions.shape == (SHORT, 4) and np.all(np.abs(rollout.actions) <= 1)
    assert rollout.rewards.shape == (SHORT,) and rollout.success.dtype == bool
    assert {"grasp_reward", "in_place_reward", "near_object"} <= set(rollout.reward_components)
    assert all(values.shape == (SHORT,) for values in rollout.reward_components.values())
    assert rollout.states["qpos"].shape[0] == SHORT
    assert rollout.states["mocap_pos"].shape == (SHORT, 1, 3)  # the Sawyer hand is a mocap body
    assert rollout.states["goal"].shape == (SHORT, 3)


def test_rollout_of_a_run_without_a_task_variation_redraws_per_episode(hammer_run, rollout):
    seed = episode_seed(RUN_SEED, 0, evaluation=True)
    assert rollout.reset_seed == seed and rollout.run_seed == RUN_SEED
    task = make(TASK_ID, seed=seed, task_variation="per-episode")
    observation, _ = task.reset(seed=seed)
    np.testing.assert_array_equal(rollout.observations[0], observation)
    other = record_rollout(hammer_run, STEP, episode=1, max_steps=2)
    assert other.reset_seed == episode_seed(RUN_SEED, 1, evaluation=True)
    assert not np.array_equal(other.observations[0], observation)


def test_rollout_of_a_fixed_run_starts_in_the_configuration_of_its_seed(tmp_path):
    path = write_run(tmp_path / "fixed", task_variation="fixed")
    first, second = (record_rollout(path, STEP, episode=e, max_steps=2) for e in (0, 1))
    observation, _ = make(TASK_ID, seed=RUN_SEED).reset()
    np.testing.assert_array_equal(first.observations[0], observation)
    np.testing.assert_array_equal(second.observations[0], observation)


def test_same_checkpoint_gives_the_same_rollout(hammer_run, rollout):
    again = record_rollout(hammer_run, STEP, max_steps=SHORT)
    np.testing.assert_array_equal(again.actions, rollout.actions)
    np.testing.assert_array_equal(again.rewards, rollout.rewards)
    np.testing.assert_array_equal(again.states["qpos"], rollout.states["qpos"])
    later = record_rollout(hammer_run, CHECKPOINT_STEPS[1], max_steps=SHORT)
    assert not np.array_equal(later.actions, rollout.actions)  # another policy, another episode


def test_restoring_a_recorded_state_reproduces_its_observation(rollout):
    # The reward also reads the episode's initial configuration: reset into the run's own.
    task = make(TASK_ID, seed=rollout.reset_seed, task_variation="per-episode")
    task.reset(seed=rollout.reset_seed)
    for index in (SHORT - 1, 0, SHORT // 2):  # out of order: nothing carries over between frames
        np.testing.assert_array_equal(
            task.set_physics_state(rollout.state(index)), rollout.observations[index]
        )
    # and stepping the restored state with the recorded action gives the recorded reward
    task.set_physics_state(rollout.state(5))
    _, reward, *_ = task.step(rollout.actions[5])
    assert reward == pytest.approx(rollout.rewards[5], rel=1e-9, abs=1e-12)


def test_files_round_trip(tmp_path, rollout):
    rollout.to_files(tmp_path / "r")
    loaded = Rollout.from_files(tmp_path / "r")
    assert loaded.summary() == rollout.summary()
    for name, values in rollout.states.items():
        np.testing.assert_array_equal(loaded.states[name], values)
        assert loaded.states[name].dtype == np.float64
    np.testing.assert_array_equal(loaded.success, rollout.success)
    for name, values in rollout.reward_components.items():
        np.testing.assert_array_equal(loaded.reward_components[name], values)
    np.testing.assert_array_equal(loaded.observations, rollout.observations)
    info = json.loads((tmp_path / "r" / INFO_FILE).read_text())
    assert info["length"] == SHORT and info["tensors_file"] == TENSORS_FILE


@pytest.mark.parametrize(
    "damage",
    ["truncate tensors", "flip a byte", "garbage json", "other format", "newer version", "pickle"],
)
def test_damaged_files_raise_corrupt_rollout_error(tmp_path, rollout, damage):
    directory = rollout.to_files(tmp_path / "r")
    tensors, info = directory / TENSORS_FILE, directory / INFO_FILE
    if damage == "truncate tensors":
        tensors.write_bytes(tensors.read_bytes()[:1000])
    elif damage == "flip a byte":
        payload = bytearray(tensors.read_bytes())
        payload[-10] ^= 0xFF
        tensors.write_bytes(bytes(payload))
    elif damage == "garbage json":
        info.write_bytes(b'{"format": "cac-expl')
    elif damage == "other format":
        info.write_text(json.dumps({"format": "something else"}))
    elif damage == "newer version":
        record = json.loads(info.read_text())
        info.write_text(json.dumps({**record, "format_version": 99}))
    else:
        import pickle

        payload = pickle.dumps({"actions": [1, 2, 3]})
        tensors.write_bytes(payload)
        record = json.loads(info.read_text())
        info.write_text(json.dumps({**record, "tensors_bytes": len(payload)}))
    with pytest.raises(CorruptRolloutError) as caught:
        Rollout.from_files(directory)
    assert str(directory) in str(caught.value)


def test_missing_rollout_is_file_not_found(tmp_path):
    with pytest.raises(FileNotFoundError):
        Rollout.from_files(tmp_path / "nothing")


@pytest.mark.parametrize("step", [1500, -1, 0, True, "1000"])
def test_step_without_checkpoint_is_a_key_error_with_a_message(hammer_run, step):
    with pytest.raises(NoCheckpointError) as caught:
        record_rollout(hammer_run, step)
    assert isinstance(caught.value, KeyError)
    assert "no checkpoint at step" in str(caught.value) and "1000, 2000" in str(caught.value)
    with pytest.raises(KeyError):
        RolloutCache(hammer_run).status(step)


def test_cache_records_atomically_and_reads_back(tmp_path):
    from rendering_runs import write_run

    run = write_run(tmp_path / "run")
    cache = RolloutCache(run)
    assert cache.get(STEP) is None
    assert cache.status(STEP)["recorded"] is False
    recorded = cache.record(STEP, max_steps=5)
    directory = cache.rollout_dir(STEP)
    assert directory == (run / "rollouts" / "policy-000001000-ep0").resolve()
    assert sorted(p.name for p in directory.iterdir()) == [INFO_FILE, TENSORS_FILE]
    assert not [p for p in directory.parent.iterdir() if ".tmp-" in p.name]
    np.testing.assert_array_equal(cache.get(STEP).actions, recorded.actions)
    assert cache.status(STEP)["recorded"] and cache.status(STEP)["n_frames"] == 5
    # a damaged cache entry is reported by get() and replaced by get_or_record()
    (directory / TENSORS_FILE).write_bytes(b"junk")
    with pytest.raises(CorruptRolloutError):
        cache.get(STEP)
    assert cache.status(STEP)["recorded"] is True  # rollout.json alone still parses
    rerecorded = cache.get_or_record(STEP)  # a full episode this time
    assert rerecorded.length == 500 and cache.get(STEP).length == 500
    np.testing.assert_array_equal(rerecorded.actions[:5], recorded.actions)
    assert cache.nearest_step(1400) == 1000 and cache.nearest_step(1600) == 2000
    assert cache.nearest_step(10**9) == 2000


def test_a_rollout_says_how_its_checkpoint_stores_the_weights(tmp_path, rollout):
    """The scene sets its replay beside the training-time evaluation: a shipped checkpoint's
    weights are stored in float16, a run's own in float32; a rollout recorded before the field
    was kept reads as unknown."""
    from support.runs import shipped_run

    assert rollout.policy_dtype == "float32"
    shipped = record_rollout(shipped_run("cac", 1), 400_000, max_steps=2)
    assert shipped.policy_dtype == "float16"
    rollout.to_files(tmp_path / "old")
    info = json.loads((tmp_path / "old" / INFO_FILE).read_text())
    del info["policy_dtype"]
    (tmp_path / "old" / INFO_FILE).write_text(json.dumps(info))
    assert Rollout.from_files(tmp_path / "old").policy_dtype is None
