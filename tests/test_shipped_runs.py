"""The hammer study shipped in checkpoints/: complete, consistent, and every checkpoint acts."""

import numpy as np
import pytest
from support.runs import SHIPPED_STUDY, shipped_run

from cac_explain import open_run
from cac_explain.agents import Policy
from cac_explain.envs import make

# Every seed shipped so far; the study grows a CAC and SAC pair at a time.
SEEDS = sorted({int(path.name.rsplit("-s", 1)[1]) for path in SHIPPED_STUDY.glob("hammer-v3-*")})
RUNS = {(algo, seed): shipped_run(algo, seed) for seed in SEEDS for algo in ("cac", "sac")}
BUDGET = 500_000


@pytest.fixture(scope="module", params=sorted(RUNS), ids=lambda key: f"{key[0]}-s{key[1]}")
def shipped(request):
    return request.param[0], open_run(RUNS[request.param], strict=True)


def test_the_study_ships_cac_and_sac_pairs_of_the_same_experiment():
    assert SEEDS and SEEDS == list(range(len(SEEDS)))
    first = open_run(RUNS[("cac", 0)], strict=True)
    for (algo, seed), path in RUNS.items():
        run = open_run(path, strict=True)
        assert (run.algo, run.seed, run.task_id) == (algo, seed, "metaworld/hammer-v3")
        # The same configuration except the algorithm and the seed (the experiment).
        differing = {k for k in run.config if run.config[k] != first.config.get(k)}
        assert differing <= {"algo", "seed"}, differing
        # ACE's settings: one configuration per seed, 10k random steps, and the full budget.
        assert run.train_config.task_variation == "fixed"
        assert run.train_config.random_steps == 10_000
        assert run.timeline["step"].iloc[-1] == BUDGET
        assert [s for s, _ in run.checkpoints] == [s for s, _ in first.checkpoints]
        # The same numerics too: run.json's precision is the one every train record ran in.
        ran_in = {record["bf16_matmuls"] for record in run.records("train")}
        assert ran_in == {float(run.config["agent"]["bf16"])}, ran_in


def test_one_timeline_record_per_interval(shipped):
    algo, run = shipped
    interval = run.config["causal_interval"]
    assert run.timeline["step"].tolist() == list(range(interval, BUDGET + 1, interval))
    weights = run.timeline[[f"weights[{name}]" for name in run.action_names]].to_numpy()
    np.testing.assert_allclose(weights.mean(axis=1), 1.0, atol=1e-9)
    assert run.timeline["applied"].all() == (algo == "cac")
    every = run.config["eval_every"]
    assert run.metrics["step"].tolist() == list(range(every, BUDGET + 1, every))
    assert run.metrics["success_rate"].between(0, 1).all()
    # Every training episode is counted once: as many as the last record's running counter.
    episodes = run.training_episodes()
    assert episodes["episodes"].sum() == run.records("train")[-1]["episodes"] > 0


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


def test_the_shipped_study_is_compact():
    # rollouts/ is a local render cache, ignored by git.
    shipped_files = [
        f
        for run in RUNS.values()
        for pattern in ("*.json*", "*.md", "checkpoints/*", "checks/*.json", "posthoc/*.json")
        for f in run.glob(pattern)
    ]
    assert sum(f.stat().st_size for f in shipped_files) <= 60 * 2**20
    for run in RUNS.values():
        assert not (run / "resume").exists()  # no optimiser state or replay buffer in the repo
        assert (run / "README.md").is_file()


def test_every_checkpoint_carries_its_post_hoc_evaluations():
    """Both protocols of `cac-explain evaluate`, 20 episodes each, at every shipped checkpoint
    (`cac-explain evaluate checkpoints/hammer-study --episodes 20`), and the README says so."""
    from cac_explain.runs import open_run

    for run_dir in RUNS.values():
        run = open_run(run_dir)
        final = [step for step, _ in run.checkpoints]
        readme = (run_dir / "README.md").read_text()
        assert "- Post hoc evaluation (`cac-explain evaluate`" in readme
        episodes = run.posthoc_evaluations
        for protocol in ("stochastic", "held-out"):
            mine = episodes[episodes["protocol"] == protocol]
            for step in final:
                assert (mine["step"] == step).sum() == 20, (run_dir.name, protocol, step)
        assert episodes["success"].notna().all()


def test_every_seed_and_stage_is_checked_and_the_readme_quotes_the_aggregate():
    """The stage checks ship with the study: every (seed, stage) pair of each group's stages as
    the code cuts them now has its stored check (a change to the stage segmentation shows here
    until the checks are run again), and the README quotes each group's aggregate."""
    from cac_explain.explain.groups import group_stages, seed_series
    from cac_explain.explain.stage_checks import StageCheckRun, aggregate, stage_pairs

    readme = (SHIPPED_STUDY.parents[1] / "README.md").read_text()
    for algo in ("cac", "sac"):
        runs = [(f"hammer-v3-{algo}-s{seed}", open_run(RUNS[(algo, seed)])) for seed in SEEDS]
        stages = group_stages([seed_series(run, i) for i, run in runs], runs[0][1].action_names)
        wanted, done = stage_pairs([StageCheckRun.of(run, i) for i, run in runs], stages)
        assert len(done) == len(wanted) == sum(len(stages) for _ in runs), algo
        checks = aggregate(done, len(wanted))
        for low, high in (checks.ci, checks.seed_ci):
            assert f"[{low:+.2f}, {high:+.2f}]" in readme, (algo, low, high)
        assert f"{checks.mean_rho:+.2f} ({len(checks.with_rho)} pairs" in readme
