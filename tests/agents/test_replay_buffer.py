"""ReplayBuffer: ring order of newest(n), sampling, truncation vs termination, resume state."""

import numpy as np
import pytest
import torch

from cac_explain.agents import ReplayBuffer


def fill(replay, n, start=0):
    for t in range(start, start + n):
        replay.add(
            obs=np.full(replay.obs_dim, t, dtype=np.float64),
            action=np.full(replay.act_dim, -t, dtype=np.float64),
            reward=float(t),
            next_obs=np.full(replay.obs_dim, t + 1, dtype=np.float64),
            terminated=t % 3 == 0,
        )


def test_newest_is_chronological_across_wrap_around():
    replay = ReplayBuffer(capacity=5, obs_dim=3, act_dim=2)
    fill(replay, 8)  # rows now hold t = 5, 6, 7, 3, 4 (write position 3)
    obs, actions, rewards = replay.newest(4)
    np.testing.assert_array_equal(rewards, [4, 5, 6, 7])
    np.testing.assert_array_equal(obs[:, 0], [4, 5, 6, 7])
    np.testing.assert_array_equal(actions[:, 1], [-4, -5, -6, -7])
    assert obs.dtype == np.float64 and obs.shape == (4, 3)
    # Asking for more than is stored gives everything, oldest first.
    np.testing.assert_array_equal(replay.newest(100)[2], [3, 4, 5, 6, 7])
    assert len(replay) == 5


def test_newest_before_the_buffer_fills():
    replay = ReplayBuffer(capacity=10, obs_dim=1, act_dim=1)
    fill(replay, 3)
    np.testing.assert_array_equal(replay.newest(5)[2], [0, 1, 2])


def test_sample_returns_stored_transitions_and_is_seeded():
    replay = ReplayBuffer(capacity=50, obs_dim=2, act_dim=1)
    fill(replay, 30)
    batch = replay.sample(16, torch.Generator().manual_seed(1))
    t = batch.rewards
    assert batch.obs.shape == (16, 2) and batch.actions.shape == (16, 1) and t.shape == (16,)
    assert torch.all(t < 30)
    torch.testing.assert_close(batch.obs[:, 0], t)
    torch.testing.assert_close(batch.next_obs[:, 1], t + 1)
    # Termination is stored as given: truncated steps are passed as terminated=False, so they
    # keep (1 - terminated) = 1 and bootstrap.
    torch.testing.assert_close(batch.terminated, (t % 3 == 0).float())
    again = replay.sample(16, torch.Generator().manual_seed(1))
    torch.testing.assert_close(again.rewards, t)


def test_sample_from_empty_buffer_is_an_error():
    with pytest.raises(ValueError, match="empty"):
        ReplayBuffer(4, 1, 1).sample(2)


def test_state_dict_round_trip_keeps_order_and_position():
    replay = ReplayBuffer(capacity=6, obs_dim=2, act_dim=2)
    fill(replay, 9)
    restored = ReplayBuffer(capacity=6, obs_dim=2, act_dim=2)
    restored.load_state_dict(replay.state_dict())
    for a, b in zip(replay.newest(6), restored.newest(6), strict=True):
        np.testing.assert_array_equal(a, b)
    fill(replay, 2, start=9)
    fill(restored, 2, start=9)
    np.testing.assert_array_equal(replay.newest(6)[2], restored.newest(6)[2])


def test_partial_state_round_trip_and_capacity_mismatch():
    replay = ReplayBuffer(capacity=6, obs_dim=2, act_dim=2)
    fill(replay, 4)
    state = replay.state_dict()
    assert state["obs"].shape == (4, 2)  # only the filled rows are saved
    bigger = ReplayBuffer(capacity=10, obs_dim=2, act_dim=2)
    bigger.load_state_dict(state)
    np.testing.assert_array_equal(bigger.newest(4)[2], [0, 1, 2, 3])
    fill(replay, 4, start=4)  # now full and wrapped
    with pytest.raises(ValueError, match="capacity"):
        bigger.load_state_dict(replay.state_dict())
