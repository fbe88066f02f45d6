"""The hammer runs shipped in checkpoints/: complete, consistent, and every checkpoint acts."""

from pathlib import Path

import numpy as np
import pytest

from cac_explain import open_run
from cac_explain.agents import Policy
from cac_explain.envs import make

CHECKPOINTS = Path(__file__).resolve().parents[1] / "checkpoints"
RUNS = {"cac": CHECKPOINTS / "hammer-v3-cac-s0", "sac": CHECKPOINTS / "hammer-v3-sac-s0"}


@pytest.fixture(scope="module", params=sorted(RUNS))
def shipped(request):
    return request.param, open_run(RUNS[request.param], strict=True)


def test_both_runs_are_the_same_experiment_but_for_the_algorithm():
    cac, sac = (open_run(RUNS[a], strict=True) for a in ("cac", "sac"))
    assert (cac.algo, sac.algo) == ("cac", "sac")
    assert cac.task_id == sac.task_id == "metaworld/hammer-v3"
    differing = {k for k in cac.config if cac.config[k] != sac.config.get(k)}
    assert differing == {"algo"}
    assert [s for s, _ in cac.checkpoints] == [s for s, _ in sac.checkpoints]


def test_one_timeline_record_per_interval(shipped):
    algo, run = shipped
    interval = run.config["causal_interval"]
    last = run.checkpoints[-1][0]
    assert run.timeline["step"].tolist() == list(range(interval, last + 1, interval))
    weights = run.timeline[[f"weights[{name}]" for name in run.action_names]].to_numpy()
    np.testing.assert_allclose(weights.mean(axis=1), 1.0, atol=1e-9)
    assert run.timeline["applied"].all() == (algo == "cac")
    every = run.config["eval_every"]
    assert run.metrics["step"].tolist() == list(range(every, last + 1, every))
    assert run.metrics["success_rate"].between(0, 1).all()


def test_every_checkpoint_loads_and_acts_in_the_task(shipped):
    _, run = shipped
    assert len(run.checkpoints) >= 20
    task = make(run.task_id, seed=0)
    first_observation, _ = task.reset(seed=0)
    actions = []
    for step, _ in run.checkpoints:
        tensors, metadata = run.load_policy_tensors(step)
        assert metadata["step"] == step
        policy = Policy.from_state_dict(tensors, metadata["policy"])
        observation = first_observation
        for _ in range(3):
            action = policy.act(observation, deterministic=True)
            assert action.shape == (4,) and np.all(np.abs(action) <= 1.0)
            observation, *_ = task.step(action)
        actions.append(policy.act(first_observation, deterministic=True))
    # Training changed the policy: not every checkpoint acts the same.
    assert np.ptp(np.array(actions), axis=0).max() > 1e-3


def test_shipped_runs_are_compact():
    shipped_files = [
        f for run in RUNS.values() for f in [*run.glob("*.json*"), *(run / "checkpoints").iterdir()]
    ]  # rollouts/ is a local render cache, ignored by git
    assert sum(f.stat().st_size for f in shipped_files) <= 60 * 2**20
    for run in RUNS.values():
        assert not (run / "resume").exists()  # no optimiser state or replay buffer in the repo


def test_a_run_from_before_the_task_variation_replays_its_per_episode_draws(shipped):
    from cac_explain.envs.seeding import episode_seed
    from cac_explain.rendering import record_rollout

    _, run = shipped
    assert "task_variation" not in run.config  # trained before the field: opens as per-episode
    step = run.checkpoints[0][0]
    first, second = (record_rollout(run.path, step, episode=e, max_steps=2) for e in (0, 1))
    seed = episode_seed(run.seed, 0, evaluation=True)
    task = make(run.task_id, seed=seed, task_variation="per-episode")
    np.testing.assert_array_equal(first.observations[0], task.reset(seed=seed)[0])
    assert not np.array_equal(first.observations[0], second.observations[0])
