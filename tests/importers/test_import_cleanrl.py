"""CleanRL's saved models imported as runs. The `cleanrl` package does not install here, so the
networks are built here with the layout of CleanRL's scripts (td3_continuous_action.py's and
ddpg_continuous_action.py's `Actor` and `QNetwork`, ppo_continuous_action.py's `Agent`: the same
attributes, hence the same state-dict keys and shapes), trained briefly for real on the suite's
own env as those scripts train them, and saved as they save them: `torch.save` of the tuple of
state dicts (TD3, DDPG) or of the agent's state dict (PPO) to
`runs/{run_name}/{exp_name}.cleanrl_model`."""

import copy
import itertools
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest

# MuJoCo takes its GL backend at import: ours (off-screen EGL) before any env is made here.
import cac_explain.rendering  # noqa: F401

torch = pytest.importorskip("torch")
from torch import nn  # noqa: E402

from cac_explain.agents import Policy  # noqa: E402
from cac_explain.cli import main  # noqa: E402
from cac_explain.explain.intervention import intervention_check  # noqa: E402
from cac_explain.importers.cleanrl import (  # noqa: E402
    CleanRLFormatError,
    import_cleanrl,
    read_model,
)
from cac_explain.runs import open_run  # noqa: E402

PENDULUM, PENDULUM_ENV = "gym/InvertedPendulum-v5", "InvertedPendulum-v5"  # actions in [-3, 3]
REACHER, REACHER_ENV = "gym/Reacher-v5", "Reacher-v5"  # declares reward terms: dist, ctrl
HIDDEN = 256  # the off-policy scripts' width
PPO_HIDDEN = 64


class Actor(nn.Module):
    """The TD3 and DDPG scripts' actor: tanh of `fc_mu`, scaled onto the env's bounds by two
    buffers."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__()
        low, high = env.action_space.low, env.action_space.high
        self.fc1 = nn.Linear(env.observation_space.shape[0], HIDDEN)
        self.fc2 = nn.Linear(HIDDEN, HIDDEN)
        self.fc_mu = nn.Linear(HIDDEN, low.shape[0])
        self.register_buffer("action_scale", torch.tensor((high - low) / 2.0, dtype=torch.float32))
        self.register_buffer("action_bias", torch.tensor((high + low) / 2.0, dtype=torch.float32))

    def forward(self, obs):
        hidden = torch.relu(self.fc2(torch.relu(self.fc1(obs))))
        return torch.tanh(self.fc_mu(hidden)) * self.action_scale + self.action_bias


class QNetwork(nn.Module):
    """The TD3 and DDPG scripts' critic, on the observation and the action side by side."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__()
        inputs = env.observation_space.shape[0] + env.action_space.shape[0]
        self.fc1 = nn.Linear(inputs, HIDDEN)
        self.fc2 = nn.Linear(HIDDEN, HIDDEN)
        self.fc3 = nn.Linear(HIDDEN, 1)

    def forward(self, obs, action):
        hidden = torch.relu(self.fc2(torch.relu(self.fc1(torch.cat([obs, action], 1)))))
        return self.fc3(hidden)


class Agent(nn.Module):
    """The PPO script's agent: a Tanh critic, a Tanh mean and a state-independent log std."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__()
        obs_dim, act_dim = env.observation_space.shape[0], env.action_space.shape[0]

        def mlp(outputs):
            return nn.Sequential(nn.Linear(obs_dim, PPO_HIDDEN), nn.Tanh(),
                                 nn.Linear(PPO_HIDDEN, PPO_HIDDEN), nn.Tanh(),
                                 nn.Linear(PPO_HIDDEN, outputs))  # fmt: skip

        self.critic = mlp(1)
        self.actor_mean = mlp(act_dim)
        self.actor_logstd = nn.Parameter(torch.zeros(1, act_dim))

    def distribution(self, obs):
        mean = self.actor_mean(obs)
        return torch.distributions.Normal(mean, self.actor_logstd.expand_as(mean).exp())


def random_transitions(env_id, n, seed=0):
    """`n` transitions of uniformly drawn actions, as the off-policy scripts act before
    `learning_starts`, on `RecordEpisodeStatistics(gym.make(env_id))` as they wrap it."""
    env = gym.wrappers.RecordEpisodeStatistics(gym.make(env_id))
    env.action_space.seed(seed)
    obs, _ = env.reset(seed=seed)
    rows = []
    for _ in range(n):
        action = env.action_space.sample()
        next_obs, reward, terminated, truncated, _ = env.step(action)
        rows.append((obs, action, reward, next_obs, float(terminated)))
        obs = env.reset()[0] if terminated or truncated else next_obs
    env.close()
    return [
        torch.as_tensor(np.array(column), dtype=torch.float32) for column in zip(*rows, strict=True)
    ]


def train_off_policy(env_id, *, twin, updates, seed=0):
    """A TD3 (`twin`: two critics, target smoothing, delayed actor) or DDPG actor and critics,
    trained for `updates` gradient steps on real transitions; a snapshot of the state dicts,
    as the script saves them, every `updates // 2` steps."""
    torch.manual_seed(seed)
    env = gym.make(env_id)
    actor, critics = Actor(env), [QNetwork(env) for _ in range(2 if twin else 1)]
    env.close()
    target_actor, targets = copy.deepcopy(actor), copy.deepcopy(critics)
    q_optimizer = torch.optim.Adam([p for q in critics for p in q.parameters()], lr=3e-4)
    actor_optimizer = torch.optim.Adam(actor.parameters(), lr=3e-4)
    obs, actions, rewards, next_obs, terminations = random_transitions(env_id, 1000, seed)
    low, high = actor.action_bias - actor.action_scale, actor.action_bias + actor.action_scale
    generator = torch.Generator().manual_seed(seed)
    snapshots = []
    for update in range(1, updates + 1):
        batch = torch.randint(len(obs), (64,), generator=generator)
        with torch.no_grad():
            next_action = target_actor(next_obs[batch])
            if twin:
                noise = (torch.randn(next_action.shape, generator=generator) * 0.2).clamp(-0.5, 0.5)
                next_action = (next_action + noise * actor.action_scale).clamp(low, high)
            next_q = torch.stack([q(next_obs[batch], next_action) for q in targets]).min(0).values
            target = rewards[batch] + 0.99 * (1 - terminations[batch]) * next_q.view(-1)
        q_loss = sum(
            nn.functional.mse_loss(q(obs[batch], actions[batch]).view(-1), target) for q in critics
        )
        q_optimizer.zero_grad()
        q_loss.backward()
        q_optimizer.step()
        if update % 2 == 0:
            actor_loss = -critics[0](obs[batch], actor(obs[batch])).mean()
            actor_optimizer.zero_grad()
            actor_loss.backward()
            actor_optimizer.step()
            pairs = [(actor, target_actor), *zip(critics, targets, strict=True)]
            for net, target_net in pairs:
                for param, target_param in zip(
                    net.parameters(), target_net.parameters(), strict=True
                ):
                    target_param.data.copy_(0.005 * param.data + 0.995 * target_param.data)
        if update % (updates // 2) == 0:
            saved = (actor.state_dict(), *[q.state_dict() for q in critics])
            snapshots.append(copy.deepcopy(saved))
    return actor, snapshots, obs


RUN_TIMES = itertools.count()  # the `int(time.time())` that ends a run name, unique per model


def save_model(folder, exp_name, saved, env_id=PENDULUM_ENV):
    """`torch.save(saved, f"runs/{run_name}/{exp_name}.cleanrl_model")`, as the scripts save."""
    run_folder = folder / "runs" / f"{env_id}__{exp_name}__1__{next(RUN_TIMES)}"
    run_folder.mkdir(parents=True)
    path = run_folder / f"{exp_name}.cleanrl_model"
    torch.save(saved, path)
    return path


@pytest.fixture(scope="module")
def td3_models(tmp_path_factory):
    torch.set_num_threads(1)
    folder = tmp_path_factory.mktemp("cleanrl-td3")
    _, snapshots, obs = train_off_policy(PENDULUM_ENV, twin=True, updates=300)
    paths = [save_model(folder, "td3_continuous_action", saved) for saved in snapshots]
    return folder, paths, snapshots, obs


@pytest.fixture(scope="module")
def td3_import(td3_models):
    folder, paths, _, _ = td3_models
    # The later model first: each model's step is given beside it, in the models' order.
    run_dir = import_cleanrl(
        paths[::-1], folder / "run", task_id=PENDULUM, steps=[2000, 1000], causal_samples=300,
        eval_episodes=2, exploration_noise=0.2,
    )  # fmt: skip
    return open_run(run_dir)


def loaded_policy(run, step):
    tensors, meta = run.load_policy_tensors(step)
    return Policy.from_state_dict(tensors, meta["policy"])


def test_one_timeline_record_per_model_at_its_given_step(td3_import, td3_models):
    run = td3_import
    _, paths, _, _ = td3_models
    assert [r["step"] for r in run.records("timeline")] == [1000, 2000]
    assert [step for step, _ in run.checkpoints] == [1000, 2000]
    assert [r["step"] for r in run.records("eval")] == [1000, 2000]
    for record in run.records("timeline"):
        assert record["applied"] is False and record["n_samples"] == 300
        for key in ("weights", "weights_lo", "weights_hi"):
            assert len(record[key]) == len(run.action_names) == 1
    assert run.algo == "cleanrl-td3" and not run.weights_applied and not run.trained_here
    assert run.exploration_noise == 0.2
    # In the timeline's order.
    assert run.contract.source_files == tuple(f"{p.parent.name}/{p.name}" for p in paths)
    assert run.provenance.startswith("imported from CleanRL, weights computed post hoc")
    # InvertedPendulum declares no reward terms: none are fitted, none recorded.
    assert run.reward_terms is None and "terms" not in run.records("timeline")[0]


def test_the_loaded_td3_policy_acts_as_the_actor(td3_import, td3_models):
    _, _, snapshots, obs = td3_models
    env = gym.make(PENDULUM_ENV)
    actor = Actor(env)
    env.close()
    wide = np.random.default_rng(0).uniform(-2.0, 2.0, (500, 4)).astype(np.float32)
    observations = torch.cat([obs, torch.as_tensor(wide)])
    for step, saved in zip((1000, 2000), snapshots, strict=True):
        actor.load_state_dict(saved[0])
        with torch.no_grad():
            theirs = (actor(observations) - actor.action_bias) / actor.action_scale
        ours = loaded_policy(td3_import, step).act(observations.numpy(), deterministic=True)
        np.testing.assert_allclose(ours, theirs.numpy(), atol=1e-5)
        # Many actions off tanh's flat ends, where a wrong trunk or head would show.
        assert (np.abs(theirs.numpy()) < 0.9).mean() > 0.2


def test_an_imported_model_replays_in_the_scene_and_the_check(td3_import):
    from PIL import Image

    from cac_explain.rendering import RolloutCache

    cache = RolloutCache(td3_import.path)
    rollout = cache.record(2000, max_steps=3)
    assert rollout.length == 3 and rollout.checkpoint_step == 2000
    frames = cache.render(2000, 64, 48, None)
    with Image.open(next(iter(sorted(frames.glob("*.jpg"))))) as frame:
        assert frame.size == (64, 48)
    result = intervention_check(td3_import, 1000, episodes=1, max_episode_steps=5)
    assert result.weights_applied is False and len(result.return_effects) == 1


def test_serve_lists_the_import_and_its_stages(td3_import):
    from support.server import Server

    with Server(td3_import.path) as server:
        (summary,) = server.get("/api/runs").json()
        assert summary["algo"] == "cleanrl-td3" and summary["intervals"] == 2
        assert summary["provenance"].startswith("imported from CleanRL, weights computed")
        stages = server.get(f"/api/runs/{summary['id']}/stages").json()
        assert stages["source"] == "detected" and stages["stages"]


def test_a_ddpg_model_acts_as_its_actor_and_fits_the_tasks_reward_terms(tmp_path):
    torch.set_num_threads(1)
    actor, snapshots, obs = train_off_policy(REACHER_ENV, twin=False, updates=200)
    path = save_model(tmp_path, "ddpg_continuous_action", snapshots[-1], REACHER_ENV)
    assert len(torch.load(path, weights_only=True)) == 2  # (actor, qf1)
    run = open_run(import_cleanrl([path], tmp_path / "run", task_id=REACHER, steps=[5000],
                                  causal_samples=300, eval_episodes=1))  # fmt: skip
    assert run.algo == "cleanrl-ddpg" and run.contract.source_algo == "ddpg"
    with torch.no_grad():
        theirs = (actor(obs) - actor.action_bias) / actor.action_scale
    ours = loaded_policy(run, 5000).act(obs.numpy())
    np.testing.assert_allclose(ours, theirs.numpy(), atol=1e-5)
    # Reacher declares its terms: run.json records the declaration, the step fits each term.
    assert run.reward_terms["names"] == ["dist", "ctrl"]
    (record,) = run.records("timeline")
    assert set(record["terms"]) == {"dist", "ctrl"}
    assert all(len(term["weights"]) == 2 for term in record["terms"].values())


def cleanrl_ppo_env(env_id, gamma=0.99):
    """The PPO script's env: its wrappers in its order (Gymnasium 1.x asks TransformObservation
    for the space it leaves, which the script's older Gymnasium did not)."""
    env = gym.make(env_id)
    env = gym.wrappers.FlattenObservation(env)
    env = gym.wrappers.RecordEpisodeStatistics(env)
    env = gym.wrappers.ClipAction(env)
    env = gym.wrappers.NormalizeObservation(env)
    env = gym.wrappers.TransformObservation(
        env, lambda obs: np.clip(obs, -10, 10), env.observation_space
    )
    env = gym.wrappers.NormalizeReward(env, gamma=gamma)
    return gym.wrappers.TransformReward(env, lambda reward: np.clip(reward, -10, 10))


def train_ppo(env_id, *, iterations=2, num_steps=512, epochs=10, minibatches=8, seed=0):
    """The PPO script's loop, small: rollouts through its wrappers, GAE, the clipped surrogate
    and value losses; iterations * epochs * minibatches gradient steps (160)."""
    torch.manual_seed(seed)
    envs = gym.vector.SyncVectorEnv(
        [lambda: cleanrl_ppo_env(env_id)], autoreset_mode=gym.vector.AutoresetMode.SAME_STEP
    )
    agent = Agent(envs.envs[0])
    optimizer = torch.optim.Adam(agent.parameters(), lr=3e-4, eps=1e-5)
    next_obs = torch.as_tensor(envs.reset(seed=seed)[0], dtype=torch.float32)
    next_done = torch.zeros(1)
    for _ in range(iterations):
        observations, actions, logprobs, rewards, dones, values = [], [], [], [], [], []
        for _ in range(num_steps):
            with torch.no_grad():
                distribution = agent.distribution(next_obs)
                action = distribution.sample()
                values.append(agent.critic(next_obs).view(-1))
            observations.append(next_obs)
            dones.append(next_done)
            actions.append(action)
            logprobs.append(distribution.log_prob(action).sum(1))
            obs, reward, terminated, truncated, _ = envs.step(action.numpy())
            rewards.append(torch.as_tensor(reward, dtype=torch.float32))
            next_obs = torch.as_tensor(obs, dtype=torch.float32)
            next_done = torch.as_tensor(np.logical_or(terminated, truncated), dtype=torch.float32)
        with torch.no_grad():
            next_value = agent.critic(next_obs).view(-1)
            advantages, last = torch.zeros(num_steps), torch.zeros(1)
            for t in reversed(range(num_steps)):
                following = next_value if t == num_steps - 1 else values[t + 1]
                alive = 1.0 - (next_done if t == num_steps - 1 else dones[t + 1])
                delta = rewards[t] + 0.99 * following * alive - values[t]
                last = delta + 0.99 * 0.95 * alive * last
                advantages[t] = last
            returns = advantages + torch.cat(values)
        b_obs, b_actions = torch.cat(observations), torch.cat(actions)
        b_logprobs = torch.cat(logprobs)
        size = num_steps // minibatches
        for _ in range(epochs):
            for batch in torch.randperm(num_steps).split(size):
                distribution = agent.distribution(b_obs[batch])
                ratio = (distribution.log_prob(b_actions[batch]).sum(1) - b_logprobs[batch]).exp()
                advantage = advantages[batch]
                advantage = (advantage - advantage.mean()) / (advantage.std() + 1e-8)
                policy_loss = torch.max(
                    -advantage * ratio, -advantage * ratio.clamp(0.8, 1.2)
                ).mean()
                value_loss = 0.5 * ((agent.critic(b_obs[batch]).view(-1) - returns[batch]) ** 2)
                loss = policy_loss + 0.5 * value_loss.mean()
                optimizer.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(agent.parameters(), 0.5)
                optimizer.step()
    return agent, envs


@pytest.fixture(scope="module")
def ppo_model(tmp_path_factory):
    torch.set_num_threads(1)
    folder = tmp_path_factory.mktemp("cleanrl-ppo")
    agent, envs = train_ppo(PENDULUM_ENV)
    path = save_model(folder, "ppo_continuous_action", agent.state_dict())
    # The two lines docs/import.md gives, run in the training process as a user would run them.
    rms = envs.envs[0].get_wrapper_attr("obs_rms")
    np.savez(path.parent / "obs_stats.npz", mean=rms.mean, var=rms.var)
    return folder, path, agent, envs


def test_a_ppo_model_acts_and_spreads_as_the_agent_with_its_statistics(ppo_model):
    folder, path, agent, envs = ppo_model
    run = open_run(import_cleanrl([path], folder / "run", task_id=PENDULUM, steps=[1024],
                                  causal_samples=300, eval_episodes=1,
                                  obs_stats=[path.parent / "obs_stats.npz"]))  # fmt: skip
    assert run.algo == "cleanrl-ppo" and run.contract.obs_stats.endswith("/obs_stats.npz")
    ours = loaded_policy(run, 1024)
    # The agent's own view of raw observations: the script's NormalizeObservation, frozen, and
    # its clip to +-10.
    normalizer = envs.envs[0]
    while not isinstance(normalizer, gym.wrappers.NormalizeObservation):
        normalizer = normalizer.env
    normalizer.update_running_mean = False
    raw = random_transitions(PENDULUM_ENV, 500)[0].numpy()
    wide = np.random.default_rng(1).uniform(-2.0, 2.0, (500, 4)).astype(np.float32)
    raw = np.concatenate([raw, wide])
    seen = torch.as_tensor(np.clip(normalizer.observation(raw), -10, 10))
    with torch.no_grad():
        theirs = agent.distribution(seen)
        mean, log_std = ours(torch.as_tensor(raw))
    # Ours is CleanRL's Gaussian in [-1, 1] units: the bounds [-3, 3] scale it by 1/3.
    np.testing.assert_allclose(3.0 * mean.numpy(), theirs.mean.numpy(), atol=1e-5)
    their_log_std = theirs.stddev.log().numpy()
    np.testing.assert_allclose(log_std.detach().numpy() + np.log(3.0), their_log_std, atol=1e-5)
    # Deterministic: the mean, clipped as ClipAction clips it.
    clipped = theirs.mean.clamp(-3.0, 3.0).numpy()
    np.testing.assert_allclose(3.0 * ours.act(raw), clipped, atol=1e-5)
    assert np.ptp(theirs.mean.numpy()) > 0.01  # trained: its mean varies with the observation
    result = intervention_check(run, 1024, episodes=1, max_episode_steps=5)
    assert result.settings.perturbation == "clipped_gaussian_std"


class Payload:
    """Unpickling this creates a file: the side effect a hostile model hopes for."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (open, (str(self.marker), "w"))


def refused(paths, run_dir, match, **kwargs):
    """The import refuses in one line matching `match`, and writes nothing."""
    kwargs.setdefault("task_id", PENDULUM)
    kwargs.setdefault("steps", [1000] * len(paths))
    with pytest.raises(CleanRLFormatError, match=match) as caught:
        import_cleanrl(paths, run_dir, **kwargs)
    assert "\n" not in str(caught.value)
    assert not run_dir.exists()


def test_hostile_and_foreign_files_are_refused_in_one_line(td3_models, ppo_model, tmp_path):
    _, paths, snapshots, _ = td3_models
    actor, qf1, qf2 = snapshots[0]
    marker = tmp_path / "pwned"
    # A class instance where a critic's state dict belongs: torch's weights-only loader stops at
    # its global, before anything runs.
    hostile = save_model(tmp_path, "td3_continuous_action", (actor, Payload(marker), qf2))
    refused([hostile], tmp_path / "a", r"not a file of tensors, never unpickled here "
            r"\(Unsupported global: GLOBAL io\.open")  # fmt: skip
    plain = tmp_path / "plain.cleanrl_model"
    plain.write_bytes(pickle.dumps(Payload(marker)))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the one line is all the user reads: no warning first
        refused([plain], tmp_path / "b", r"never unpickled here \(Unsupported operand \d+\)$")
    assert not marker.exists()
    # The right layout on the wrong task.
    refused(paths[:1], tmp_path / "c", "observations of 4 dimensions; gym/Hopper-v5 has 11",
            task_id="gym/Hopper-v5")  # fmt: skip
    # Buffers for other bounds than the task's: tanh's output would not be the task's action.
    narrow = {**actor, "action_scale": torch.ones(1)}
    other = save_model(tmp_path, "td3_continuous_action", (narrow, qf1, qf2))
    refused([other], tmp_path / "d", r"action bounds \[-1\.0\] \.\. \[1\.0\] \(action_bias -\+ "
            r"action_scale\); gym/InvertedPendulum-v5 has \[-3\.0\] \.\. \[3\.0\]")  # fmt: skip
    # PPO's normalised observations without their statistics.
    _, ppo_path, _, _ = ppo_model
    refused([ppo_path], tmp_path / "e", "CleanRL's PPO acts on NormalizeObservation's "
            "normalised observations, whose statistics it does not save")  # fmt: skip
    refused(paths[:1], tmp_path / "f", "acts on raw observations; --obs-stats is for PPO",
            obs_stats=[ppo_path.parent / "obs_stats.npz"])  # fmt: skip


def test_unknown_layouts_are_refused_in_one_line(td3_models, tmp_path):
    _, paths, snapshots, _ = td3_models
    actor, qf1, qf2 = snapshots[0]
    lone = save_model(tmp_path, "td3_continuous_action", actor)
    refused([lone], tmp_path / "a", r"OrderedDict of 8 entries, not a layout CleanRL saves; "
            r"supported: the models of td3_continuous_action\.py")  # fmt: skip
    four = save_model(tmp_path, "td3_continuous_action", (actor, qf1, qf2, qf2))
    refused([four], tmp_path / "b", "tuple of 4 entries, not a layout CleanRL saves")
    renamed = {k.replace("fc_mu", "mu"): v for k, v in actor.items()}
    foreign = save_model(tmp_path, "td3_continuous_action", (renamed, qf1, qf2))
    refused([foreign], tmp_path / "c", r"its actor \(the TD3 Actor's keys\) is not CleanRL's "
            r"\(missing fc_mu\.bias, fc_mu\.weight; unexpected mu\.bias, mu\.weight\)")  # fmt: skip
    sac = {"fc1.weight": actor["fc1.weight"], "fc_mean.weight": actor["fc_mu.weight"],
           "fc_logstd.weight": actor["fc_mu.weight"]}  # fmt: skip
    sac_path = save_model(tmp_path, "sac_continuous_action", (sac, qf1, qf2))
    refused([sac_path], tmp_path / "d", "a SAC actor .*sac_continuous_action.py never saves")
    wrong_critic = {**qf1, "fc1.weight": qf1["fc1.weight"][:, :4]}
    broken = save_model(tmp_path, "td3_continuous_action", (actor, wrong_critic, qf2))
    refused([broken], tmp_path / "e", r"qf1's fc1 has weight \(256, 4\) and bias \(256,\), not "
            r"a Linear layer from 5 inputs")  # fmt: skip
    refused(paths, tmp_path / "f", "2 models and 1 steps: CleanRL saves no step", steps=[1000])
    refused(paths, tmp_path / "g", r"two models share a step: \[1000, 1000\]")
    assert read_model(paths[0]).algo == "td3"


def test_the_cli_imports_and_says_what_is_wrong_in_one_line(td3_models, ppo_model, capsys,
                                                           tmp_path):  # fmt: skip
    _, paths, _, _ = td3_models
    command = ["import-cleanrl", str(paths[0]), str(tmp_path / "run"), "--task", PENDULUM,
               "--steps", "1000", "--causal-samples", "200", "--eval-episodes", "1",
               "--no-progress"]  # fmt: skip
    assert main(command) == 0
    assert capsys.readouterr().out.strip() == str(tmp_path / "run")
    assert [r["step"] for r in open_run(tmp_path / "run").records("timeline")] == [1000]
    _, ppo_path, _, _ = ppo_model
    assert main(["import-cleanrl", str(ppo_path), str(tmp_path / "ppo"), "--task", PENDULUM,
                 "--steps", "1000"]) == 2  # fmt: skip
    (line,) = capsys.readouterr().err.splitlines()
    assert line.startswith(f"cac-explain import-cleanrl: {ppo_path}: CleanRL's PPO acts on")
    assert main(["import-cleanrl", str(paths[0]), str(tmp_path / "x"), "--task", "gym/Nope-v0",
                 "--steps", "1000"]) == 2  # fmt: skip
    (line,) = capsys.readouterr().err.splitlines()
    assert line.startswith("cac-explain import-cleanrl: unknown task id 'gym/Nope-v0'")
    assert not (tmp_path / "ppo").exists() and not (tmp_path / "x").exists()
