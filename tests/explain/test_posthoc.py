"""Post hoc evaluation on real Meta-World reach episodes, with policies planted by hand.

Two ReLU policies whose weights are set so that their behaviour is known:
- the *memoriser* drives the hand to a fixed point, its own training configuration's goal: it
  solves that configuration whatever its noise, and almost no other;
- the *coin flip* follows the observed goal in y and z, but in x it holds still inside a dead
  zone and otherwise pushes away from where it started: its first noise draws choose a side,
  and only one side passes the goal. It succeeds in about half its sampled episodes, and its
  deterministic policy, never leaving the dead zone, fails its own configuration.
"""

import json

import numpy as np
import pytest
import torch
from support.runs import RunBuilder

from cac_explain.agents.networks import Policy
from cac_explain.explain.posthoc import (
    HELD_OUT_SEED_BASE,
    held_out_seed,
    plan_jobs,
    protocols_of,
    run_jobs,
)
from cac_explain.runs import open_run
from cac_explain.runs.layout import posthoc_path
from cac_explain.training import preset_config

REACH = "metaworld/reach-v3"
EPISODE_STEPS = 150
HAND, GOAL = slice(0, 3), slice(36, 39)  # observation indices (envs/metaworld.py)
HAND_START_X = 0.0046  # where reach-v3 resets the hand, in every configuration
GAIN = 10.0
MEMORISER_SEED = 1  # its configuration's goal: (0.034, 0.842, 0.19)
COIN_FLIP_SEED = 5  # goal x -0.062: more than 5 cm from the start, so the hand must move there


def _own_goal(seed: int) -> np.ndarray:
    from cac_explain.envs import make

    task = make(REACH, seed=seed, max_episode_steps=EPISODE_STEPS, task_variation="fixed")
    try:
        observation, _ = task.reset(seed=0)
    finally:
        task.close()
    return observation[GOAL].astype(np.float64)


def _policy(units: list[tuple[np.ndarray, float, int, float]], log_std: list[float]) -> Policy:
    """A one-hidden-layer ReLU policy: each unit (w, b, action, c) adds c * relu(w . obs + b) to
    that action's pre-tanh mean; the log std is constant per action."""
    policy = Policy(39, 4, (len(units),), log_std_min=-5.0, log_std_max=2.0)
    with torch.no_grad():
        for module in (policy.trunk[0], policy.head):
            module.weight.zero_()
            module.bias.zero_()
        for j, (weights, bias, action, scale) in enumerate(units):
            policy.trunk[0].weight[j] = torch.as_tensor(weights, dtype=torch.float32)
            policy.trunk[0].bias[j] = bias
            policy.head.weight[action, j] = scale
        # log_std = min + (max - min) (tanh(raw) + 1) / 2, solved for raw.
        wanted = (np.asarray(log_std) + 5.0) / 3.5 - 1.0
        policy.head.bias[4:] = torch.as_tensor(np.arctanh(wanted), dtype=torch.float32)
    return policy


def _linear(action: int, weights: np.ndarray, bias: float, dead_zone: float = 0.0) -> list:
    """Units whose sum is ``weights . obs + bias`` outside +-dead_zone (0 inside), as
    relu(x - d) - relu(-x - d)."""
    return [(weights, bias - dead_zone, action, 1.0), (-weights, -bias - dead_zone, action, -1.0)]


def memoriser(goal: np.ndarray) -> Policy:
    units = []
    for axis in range(3):
        weights = np.zeros(39)
        weights[HAND.start + axis] = -GAIN
        units += _linear(axis, weights, GAIN * goal[axis])
    return _policy(units, [-1.5, -1.5, -1.5, -4.5])


def coin_flip() -> Policy:
    units = []
    for axis in (1, 2):
        weights = np.zeros(39)
        weights[GOAL.start + axis], weights[HAND.start + axis] = GAIN, -GAIN
        units += _linear(axis, weights, 0.0)
    weights = np.zeros(39)
    weights[HAND.start] = 3.0
    units += _linear(0, weights, -3.0 * HAND_START_X, dead_zone=3.0 * 0.01)
    return _policy(units, [-0.7, -3.0, -3.0, -4.5])


def planted_run(folder, name: str, seed: int, policy: Policy, steps=(1000,), evaluation=None):
    """A run of ``policy`` at ``steps``; ``evaluation``: the success rate its training-time
    evaluation recorded at the last step."""
    config = preset_config(
        "fast", task_id=REACH, algo="sac", seed=seed, metaworld_episode_steps=EPISODE_STEPS
    )
    with RunBuilder(folder / name, task_id=REACH, algo="sac", seed=seed,
                    config=config.to_dict()) as run:  # fmt: skip
        for step in steps:
            run.writer.save_policy(step, policy.state_dict(), {"policy": policy.config()})
        if evaluation is not None:
            run.evaluation(steps[-1], success_rate=evaluation, mean_return=0.0)
    return open_run(folder / name)


@pytest.fixture(scope="module")
def evaluated(tmp_path_factory):
    folder = tmp_path_factory.mktemp("posthoc")
    # What their training-time evaluations read: the memoriser solves its configuration, the
    # coin flip's deterministic policy does not (test_the_deterministic_coin_flip_fails...).
    goal = _own_goal(MEMORISER_SEED)
    runs = [
        planted_run(folder, "memoriser", MEMORISER_SEED, memoriser(goal), evaluation=1.0),
        planted_run(folder, "coin-flip", COIN_FLIP_SEED, coin_flip(), evaluation=0.0),
    ]
    jobs, done = plan_jobs(runs, episodes=20)
    assert (len(jobs), done) == (4, 0)
    run_jobs(jobs)
    return {run.path.name: open_run(run.path) for run in runs}


@pytest.fixture(scope="module")
def episodes(evaluated):
    return {name: run.posthoc_evaluations for name, run in evaluated.items()}


def _success(frame, protocol: str) -> float:
    return float(frame.loc[frame["protocol"] == protocol, "success"].astype(float).mean())


def test_the_protocols_tell_a_memoriser_from_a_coin_flip(episodes):
    memorised, flipped = episodes["memoriser"], episodes["coin-flip"]
    # The memoriser solves the configuration it trained on, sampled or not, and few others.
    assert _success(memorised, "stochastic") >= 0.9
    assert _success(memorised, "held-out") <= 0.3
    # The coin flip succeeds in about half of its sampled episodes on its own configuration.
    assert 0.25 <= _success(flipped, "stochastic") <= 0.75
    noisy = flipped[flipped["protocol"] == "stochastic"]
    assert noisy["success"].nunique() == 2  # both outcomes happen: the noise decides


def test_episodes_are_recorded_one_row_each(episodes):
    frame = episodes["memoriser"]
    assert list(frame.columns) == ["step", "protocol", "episode", "seed", "success", "return",
                                   "length"]  # fmt: skip
    assert len(frame) == 40 and set(frame["protocol"]) == {"stochastic", "held-out"}
    held_out = frame[frame["protocol"] == "held-out"]
    assert held_out["seed"].tolist() == [held_out_seed(k) for k in range(20)]
    assert (held_out["seed"] >= HELD_OUT_SEED_BASE).all()
    assert (frame["length"] == EPISODE_STEPS).all()
    # The held-out episodes are other configurations: the same policy earns other returns.
    assert held_out["return"].nunique() > 10


def test_the_deterministic_coin_flip_fails_its_own_configuration(tmp_path):
    from cac_explain.envs import make

    task = make(REACH, seed=COIN_FLIP_SEED, max_episode_steps=EPISODE_STEPS)
    policy = coin_flip()
    observation, _ = task.reset(seed=0)
    success = False
    for _ in range(EPISODE_STEPS):
        observation, _, _, _, info = task.step(policy.act(observation, deterministic=True))
        success = success or bool(info["success"])
    task.close()
    assert not success
    assert abs(observation[HAND.start] - HAND_START_X) < 0.01  # it never left the dead zone


def test_a_rerun_skips_what_is_stored_and_redoes_what_is_torn(tmp_path):
    run = planted_run(tmp_path, "again", MEMORISER_SEED, memoriser(np.zeros(3)), steps=(10, 20))
    jobs, done = plan_jobs([run], protocols=protocols_of("stochastic"), episodes=2, steps=[20])
    assert (len(jobs), done) == (1, 0)
    run_jobs(jobs)
    assert plan_jobs([run], protocols=("stochastic",), episodes=2, steps=[20]) == ([], 1)
    # More episodes, another noise seed or a torn file: run again.
    assert len(plan_jobs([run], protocols=("stochastic",), episodes=3, steps=[20])[0]) == 1
    assert len(plan_jobs([run], protocols=("stochastic",), episodes=2, steps=[20], seed=1)[0]) == 1
    path = posthoc_path(run.path, "stochastic", 20)
    path.write_text(path.read_text()[:40])
    assert len(plan_jobs([run], protocols=("stochastic",), episodes=2, steps=[20])[0]) == 1
    assert open_run(run.path).posthoc_evaluations.empty  # the torn file is not read
    with pytest.raises(ValueError, match="no run has a checkpoint at step 30"):
        plan_jobs([run], steps=[30])
    with pytest.raises(ValueError, match="protocol is one of"):
        protocols_of("greedy")
    with pytest.raises(ValueError, match="episodes must be"):
        plan_jobs([run], episodes=0)


def test_the_stochastic_episodes_repeat_for_a_seed(tmp_path):
    run = planted_run(tmp_path, "repeat", COIN_FLIP_SEED, coin_flip(), steps=(10,))
    first, _ = plan_jobs([run], protocols=("stochastic",), episodes=4)
    run_jobs(first)
    path = posthoc_path(run.path, "stochastic", 10)
    before = json.loads(path.read_text())["episodes"]
    path.unlink()
    run_jobs(first)
    assert json.loads(path.read_text())["episodes"] == before


def test_the_command_evaluates_a_folder_and_reports_bad_input(tmp_path, capsys):
    from cac_explain.cli import main

    planted_run(tmp_path, "memoriser", MEMORISER_SEED, memoriser(_own_goal(MEMORISER_SEED)))
    args = ["evaluate", str(tmp_path), "--episodes", "2", "--workers", "1", "--no-progress"]
    assert main(args) == 0
    out = capsys.readouterr()
    assert "2 checkpoint evaluations to run, 0 stored already" in out.err
    assert "memoriser" in out.out and "2/2" in out.out  # stochastic, own configuration
    assert main(args) == 0
    assert "0 checkpoint evaluations to run, 2 stored already" in capsys.readouterr().err
    assert main(["evaluate", str(tmp_path / "missing")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["evaluate", str(tmp_path), "--steps", "5"]) == 2
    assert "no run has a checkpoint at step 5" in capsys.readouterr().err
    assert main(["evaluate", str(tmp_path), "--steps", "x"]) == 2
    assert "comma-separated integers" in capsys.readouterr().err


def test_compare_scores_each_run_by_every_success_signal(evaluated, episodes):
    from cac_explain.compare import compare_runs

    scores = compare_runs(list(evaluated.values()), reps=10).runs.set_index("run")
    # The one-episode evaluation ranks them 1 and 0; the post hoc protocols say otherwise.
    assert scores.loc["memoriser", "final_success_rate"] == 1.0
    assert scores.loc["coin-flip", "final_success_rate"] == 0.0
    for name in evaluated:
        assert scores.loc[name, "final_stochastic_success"] == pytest.approx(
            _success(episodes[name], "stochastic")
        )
        assert scores.loc[name, "final_held_out_success"] == pytest.approx(
            _success(episodes[name], "held-out")
        )
