"""Stable-Baselines3 checkpoints imported as runs: real SB3 agents trained with SB3's own
CheckpointCallback on a MuJoCo task, read back without unpickling, their causal weights computed
post hoc, their policies replayed by our renderer and interventional check."""

import base64
import json
import pickle
import subprocess
import sys
import zipfile

import numpy as np
import pytest

# MuJoCo takes its GL backend at import: ours (off-screen EGL) must be chosen before SB3's own
# envs import it, or the scene cannot render in this process.
import cac_explain.rendering  # noqa: F401

sb3 = pytest.importorskip("stable_baselines3")
import torch  # noqa: E402
from stable_baselines3.common.callbacks import CheckpointCallback  # noqa: E402

from cac_explain.agents import Policy  # noqa: E402
from cac_explain.explain.intervention import intervention_check  # noqa: E402
from cac_explain.importers.sb3 import SB3FormatError, import_sb3, read_checkpoint  # noqa: E402
from cac_explain.runs import open_run  # noqa: E402

TASK = "gym/InvertedPendulum-v5"
SUITE_ENV = "InvertedPendulum-v5"
SAVE_EVERY, STEPS = 200, 600


def train_sb3(algorithm, folder, **kwargs):
    """A real SB3 agent on the suite's own env, checkpointed by SB3's CheckpointCallback (with
    its replay buffer, a .pkl the importer must leave alone)."""
    torch.set_num_threads(1)
    model = algorithm(
        "MlpPolicy", SUITE_ENV, learning_starts=100, batch_size=32, seed=0,
        policy_kwargs={"net_arch": [32, 32]}, **kwargs,
    )  # fmt: skip
    callback = CheckpointCallback(SAVE_EVERY, str(folder), save_replay_buffer=True)
    model.learn(STEPS, callback=callback)


@pytest.fixture(scope="module")
def sac_import(tmp_path_factory):
    folder = tmp_path_factory.mktemp("sb3-sac")
    train_sb3(sb3.SAC, folder / "checkpoints")
    run_dir = import_sb3(
        [folder / "checkpoints"], folder / "run", task_id=TASK, causal_samples=300,
        eval_episodes=2,
    )  # fmt: skip
    return open_run(run_dir), folder


def observations(n=16):
    return np.random.default_rng(0).uniform(-0.2, 0.2, (n, 4)).astype(np.float32)


def test_one_timeline_record_per_checkpoint_with_intervals(sac_import):
    run, folder = sac_import
    assert sorted(p.suffix for p in (folder / "checkpoints").iterdir()).count(".pkl") == 3
    assert [r["step"] for r in run.records("timeline")] == [200, 400, 600]
    assert [step for step, _ in run.checkpoints] == [200, 400, 600]
    assert [r["step"] for r in run.records("eval")] == [200, 400, 600]
    for record in run.records("timeline"):
        assert record["applied"] is False and record["n_samples"] == 300
        for key in ("weights", "weights_lo", "weights_hi"):
            assert len(record[key]) == len(run.action_names) == 1
    assert run.algo == "sb3-sac" and not run.weights_applied and not run.trained_here


def test_the_loaded_policy_acts_and_spreads_as_sb3s_own(sac_import):
    run, folder = sac_import
    # SB3's own loader on the same file (it unpickles: our test's file, not a stranger's). The
    # model in memory took one more gradient step after its last checkpoint was saved.
    model = sb3.SAC.load(folder / "checkpoints" / "rl_model_600_steps.zip")
    obs = observations()
    tensors, meta = run.load_policy_tensors(600)
    ours = Policy.from_state_dict(tensors, meta["policy"])
    theirs, _ = model.predict(obs, deterministic=True)
    # Ours act in [-1, 1]; the task maps that onto the suite's bounds [-3, 3] as SB3 does.
    np.testing.assert_allclose(3.0 * ours.act(obs, deterministic=True), theirs, atol=1e-5)
    with torch.no_grad():
        mean, log_std, _ = model.actor.get_action_dist_params(torch.as_tensor(obs))
        our_mean, our_log_std = ours(torch.as_tensor(obs))
    np.testing.assert_allclose(our_mean.numpy(), mean.numpy(), atol=1e-6)
    np.testing.assert_allclose(our_log_std.numpy(), log_std.numpy(), atol=1e-6)


def test_an_imported_checkpoint_replays_in_the_scene_and_the_check(sac_import):
    from PIL import Image

    from cac_explain.rendering import RolloutCache

    run, _ = sac_import
    cache = RolloutCache(run.path)
    rollout = cache.record(400, max_steps=3)
    assert rollout.length == 3 and rollout.checkpoint_step == 400
    frames = cache.render(400, 64, 48, None)
    with Image.open(next(iter(sorted(frames.glob("*.jpg"))))) as frame:
        assert frame.size == (64, 48)
    result = intervention_check(run, 400, episodes=1, max_episode_steps=5)
    assert result.weights_applied is False and len(result.return_effects) == 1


def test_serve_lists_the_import_and_its_stages(sac_import):
    from support.server import Server

    run, _ = sac_import
    with Server(run.path) as server:
        (summary,) = server.get("/api/runs").json()
        assert summary["algo"] == "sb3-sac" and summary["intervals"] == 3
        assert summary["provenance"].startswith("imported from Stable-Baselines3, weights computed")
        stages = server.get(f"/api/runs/{summary['id']}/stages").json()
        assert stages["source"] == "detected" and stages["stages"]


@pytest.mark.slow  # over 10 s; `make test-slow` (and CI) runs it
def test_a_td3_import_acts_as_sb3s_actor(tmp_path):
    train_sb3(sb3.TD3, tmp_path / "checkpoints")
    model = sb3.TD3.load(tmp_path / "checkpoints" / "rl_model_600_steps.zip")
    run = open_run(import_sb3([tmp_path / "checkpoints" / "rl_model_600_steps.zip"],
                              tmp_path / "run", task_id=TASK, causal_samples=200,
                              eval_episodes=1, td3_noise=0.2))  # fmt: skip
    assert run.algo == "sb3-td3" and run.exploration_noise == 0.2
    tensors, meta = run.load_policy_tensors(600)
    ours = Policy.from_state_dict(tensors, meta["policy"])
    theirs, _ = model.predict(observations(), deterministic=True)
    np.testing.assert_allclose(3.0 * ours.act(observations()), theirs, atol=1e-5)


@pytest.mark.slow  # over 10 s; `make test-slow` (and CI) runs it
def test_a_ppo_import_acts_and_spreads_as_sb3s_own(tmp_path):
    torch.set_num_threads(1)
    model = sb3.PPO("MlpPolicy", SUITE_ENV, n_steps=64, batch_size=32, n_epochs=2, seed=0,
                    policy_kwargs={"net_arch": [32, 32]})  # fmt: skip
    model.learn(128)
    model.save(tmp_path / "ppo_128_steps.zip")
    model = sb3.PPO.load(tmp_path / "ppo_128_steps.zip")
    run = open_run(import_sb3([tmp_path / "ppo_128_steps.zip"], tmp_path / "run", task_id=TASK,
                              causal_samples=200, eval_episodes=1))  # fmt: skip
    assert run.algo == "sb3-ppo" and [r["step"] for r in run.records("timeline")] == [128]
    tensors, meta = run.load_policy_tensors(128)
    ours = Policy.from_state_dict(tensors, meta["policy"])
    obs = observations()
    theirs, _ = model.predict(obs, deterministic=True)  # the mean, clipped to [-3, 3]
    np.testing.assert_allclose(3.0 * ours.act(obs), theirs, atol=1e-5)
    with torch.no_grad():
        distribution = model.policy.get_distribution(torch.as_tensor(obs)).distribution
        mean, log_std = ours(torch.as_tensor(obs))
    # Our Gaussian is SB3's in [-1, 1] units: the bounds [-3, 3] scale it by 1/3.
    np.testing.assert_allclose(3.0 * mean.numpy(), distribution.mean.numpy(), atol=1e-5)
    their_log_std = distribution.stddev.log().numpy()
    np.testing.assert_allclose(log_std.detach().numpy() + np.log(3.0), their_log_std, atol=1e-6)
    result = intervention_check(run, 128, episodes=1, max_episode_steps=5)
    assert result.settings.perturbation == "clipped_gaussian_std"


def test_a2c_and_mismatched_tasks_are_refused_in_words(tmp_path, sac_import):
    a2c = sb3.A2C("MlpPolicy", SUITE_ENV, n_steps=8, seed=0)
    a2c.save(tmp_path / "a2c_8_steps.zip")
    with pytest.raises(SB3FormatError, match=r"without PPO's clip_range \(A2C\?\); supported"):
        import_sb3([tmp_path / "a2c_8_steps.zip"], tmp_path / "a2c", task_id=TASK)
    _, folder = sac_import
    with pytest.raises(SB3FormatError, match="observations of 4 dimensions; gym/Hopper-v5 has 11"):
        import_sb3([folder / "checkpoints"], tmp_path / "hopper", task_id="gym/Hopper-v5")
    assert not (tmp_path / "a2c").exists() and not (tmp_path / "hopper").exists()


def test_a_vecnormalize_agent_needs_its_statistics_and_then_acts_as_sb3s(tmp_path):
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    torch.set_num_threads(1)
    env = VecNormalize(make_vec_env(SUITE_ENV, n_envs=1, seed=0))
    model = sb3.SAC("MlpPolicy", env, learning_starts=50, batch_size=32, seed=0,
                    policy_kwargs={"net_arch": [16, 16]})  # fmt: skip
    callback = CheckpointCallback(100, str(tmp_path / "ckpt"), save_vecnormalize=True)
    model.learn(200, callback=callback)
    with pytest.raises(SB3FormatError, match=r"trained under VecNormalize.*--obs-stats"):
        import_sb3([tmp_path / "ckpt"], tmp_path / "refused", task_id=TASK)
    # The two lines docs/import.md gives, run as a user would run them.
    stats = VecNormalize.load(str(tmp_path / "ckpt" / "rl_model_vecnormalize_200_steps.pkl"), env)
    np.savez(tmp_path / "obs_stats.npz", mean=stats.obs_rms.mean, var=stats.obs_rms.var,
             epsilon=stats.epsilon, clip_obs=stats.clip_obs)  # fmt: skip
    run = open_run(import_sb3([tmp_path / "ckpt" / "rl_model_200_steps.zip"], tmp_path / "run",
                              task_id=TASK, causal_samples=200, eval_episodes=1,
                              obs_stats=tmp_path / "obs_stats.npz"))  # fmt: skip
    tensors, meta = run.load_policy_tensors(200)
    ours = Policy.from_state_dict(tensors, meta["policy"])
    saved = sb3.SAC.load(tmp_path / "ckpt" / "rl_model_200_steps.zip")
    raw = observations()
    theirs, _ = saved.predict(stats.normalize_obs(raw), deterministic=True)
    np.testing.assert_allclose(3.0 * ours.act(raw), theirs, atol=1e-5)


class Payload:
    """Unpickling this creates a file: the side effect a hostile checkpoint hopes for."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (open, (str(self.marker), "w"))


def hostile_copy(source, target, *, policy=None, policy_kwargs=None):
    with zipfile.ZipFile(source) as original, zipfile.ZipFile(target, "w") as copy:
        for item in original.infolist():
            body = original.read(item)
            if item.filename == "policy.pth" and policy is not None:
                body = policy
            if item.filename == "data" and policy_kwargs is not None:
                data = json.loads(body)
                data["policy_kwargs"] = policy_kwargs
                body = json.dumps(data).encode()
            copy.writestr(item, body)


def test_a_hostile_zip_is_refused_or_read_without_executing_anything(sac_import, tmp_path):
    _, folder = sac_import
    source = folder / "checkpoints" / "rl_model_200_steps.zip"
    marker = tmp_path / "pwned"
    payload = pickle.dumps(Payload(marker))
    # A pickle where the policy's state dict should be: torch's weights_only loader refuses it.
    hostile_copy(source, tmp_path / "a_200_steps.zip", policy=payload)
    with pytest.raises(SB3FormatError, match=r"policy\.pth is not a plain state dict"):
        read_checkpoint(tmp_path / "a_200_steps.zip")
    # A pickle in the data JSON (policy_kwargs): its opcodes are read, never run.
    kwargs = {":type:": "<class 'dict'>", ":serialized:": base64.b64encode(payload).decode()}
    hostile_copy(source, tmp_path / "b_200_steps.zip", policy_kwargs=kwargs)
    checkpoint = read_checkpoint(tmp_path / "b_200_steps.zip")
    assert checkpoint.policy_config["activations"] == ["relu", "relu"]
    assert not marker.exists()


@pytest.mark.slow  # over 10 s; `make test-slow` (and CI) runs it
def test_the_cli_imports_and_says_what_is_wrong(sac_import, tmp_path):
    _, folder = sac_import
    command = [sys.executable, "-m", "cac_explain", "import-sb3"]
    done = subprocess.run(
        [*command, str(folder / "checkpoints" / "rl_model_200_steps.zip"), str(tmp_path / "run"),
         "--task", TASK, "--causal-samples", "200", "--eval-episodes", "1", "--no-progress"],
        capture_output=True, text=True, timeout=300, check=True,
    )  # fmt: skip
    assert done.stdout.strip() == str(tmp_path / "run")
    assert [r["step"] for r in open_run(tmp_path / "run").records("timeline")] == [200]
    missing = subprocess.run([*command, str(tmp_path / "nowhere"), str(tmp_path / "x"), "--task",
                              TASK], capture_output=True, text=True, timeout=120)  # fmt: skip
    assert missing.returncode == 2 and "neither a folder of SB3 checkpoints" in missing.stderr
