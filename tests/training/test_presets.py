"""Presets and the config's one source of truth: the episode length per preset, old run.json files,
and the command line generated from the dataclasses."""

import json
import subprocess
import sys

import pytest

from cac_explain.agents.config import LEGACY_SAC_FIELDS, SACConfig, TD3Config
from cac_explain.envs import make
from cac_explain.training import PRESETS, TrainConfig, preset_config


@pytest.mark.parametrize(
    ("preset", "episode_steps"),
    [("paper", 200), ("fast", 200), ("pytorch-sac", 500), ("pytorch-sac-fast", 500)],
)
def test_metaworld_episode_length_per_preset(preset, episode_steps):
    config = preset_config(preset, task_id="metaworld/hammer-v3")
    assert config.metaworld_episode_steps == episode_steps
    assert config.episode_steps == episode_steps
    task = make(config.task_id, **config.task_options())
    task.reset(seed=0)
    steps, truncated = 0, False
    while not truncated:
        _, _, terminated, truncated, _ = task.step(task.action_space.sample() * 0)
        steps += 1
        assert not terminated
    assert steps == episode_steps


def test_episode_length_applies_to_metaworld_only():
    assert preset_config("paper", task_id="dmc/cheetah-run").episode_steps is None
    # A run.json from before the field trained with Meta-World's own 500 steps.
    old = TrainConfig.from_dict({"task_id": "metaworld/hammer-v3", "algo": "cac"})
    assert old.episode_steps == 500


def test_the_config_answers_what_readers_ask():
    cac = preset_config("fast", task_id="metaworld/hammer-v3", seed=4)
    assert cac.weights_applied and not preset_config("paper", task_id="gym/Pendulum-v1",
                                                     algo="sac").weights_applied  # fmt: skip
    assert cac.exploration_noise == TD3Config().exploration_noise
    td3 = preset_config("paper", task_id="gym/Pendulum-v1", algo="td3",
                        agent={"exploration_noise": 0.3})  # fmt: skip
    assert td3.exploration_noise == 0.3
    # fixed: training and evaluation in the configuration of the run's seed.
    assert cac.task_options() == cac.task_options(evaluation=True) == {
        "seed": 4, "max_episode_steps": 200, "task_variation": "fixed"}  # fmt: skip
    legacy = TrainConfig.from_dict({"task_id": "metaworld/hammer-v3", "seed": 4})
    assert legacy.task_options(evaluation=True)["task_variation"] == "per-episode"
    assert legacy.task_options()["seed"] != legacy.task_options(evaluation=True)["seed"]


def test_the_causal_method_names_are_the_causal_packages():
    from cac_explain.causal import METHODS

    assert preset_config("paper", task_id="gym/Pendulum-v1").causal_method in METHODS
    from cac_explain.runs.config import CAUSAL_METHODS

    assert set(CAUSAL_METHODS) == set(METHODS)


def test_fast_differs_from_paper_only_in_width_and_batch():
    paper = preset_config("paper", task_id="metaworld/hammer-v3").to_dict()
    fast = preset_config("fast", task_id="metaworld/hammer-v3").to_dict()
    differing = {k for k in paper if paper[k] != fast[k]}
    # learning_starts follows the batch: updates begin once the replay holds more than one batch.
    assert differing == {"preset", "agent", "learning_starts"}
    assert (paper["learning_starts"], fast["learning_starts"]) == (512, 256)
    assert paper["random_steps"] == fast["random_steps"] == 10_000
    assert paper["task_variation"] == fast["task_variation"] == "fixed"
    agent_differing = {k for k in paper["agent"] if paper["agent"][k] != fast["agent"][k]}
    assert agent_differing == {"hidden_sizes", "batch_size"}
    assert fast["agent"]["hidden_sizes"] == [256, 256, 256]


def test_pytorch_sac_presets_store_the_legacy_values():
    config = preset_config("pytorch-sac-fast", task_id="metaworld/hammer-v3", algo="cac")
    agent = config.agent_config().to_dict()
    for name, value in LEGACY_SAC_FIELDS.items():
        if name != "hidden_sizes":
            assert agent[name] == value
    assert agent["hidden_sizes"] == [256, 256]


def test_run_json_written_before_the_new_fields_opens_with_its_old_values():
    old = {
        "task_id": "metaworld/hammer-v3", "algo": "cac", "preset": "fast",
        "learning_starts": 10_000,
        "agent": {"hidden_sizes": [256, 256], "batch_size": 256, "initial_alpha": 0.1,
                  "log_std_min": -5.0, "log_std_max": 2.0, "target_update_interval": 2},
    }  # fmt: skip
    config = TrainConfig.from_dict(old)
    assert config.metaworld_episode_steps == 500
    assert config.task_variation == "per-episode"
    assert config.random_steps == config.learning_starts == 10_000
    assert config.agent_config() == SACConfig(
        **{**LEGACY_SAC_FIELDS, "hidden_sizes": (256, 256), "batch_size": 256}
    )
    td3 = TrainConfig.from_dict({"task_id": "gym/Pendulum-v1", "algo": "td3", "agent": {}})
    assert td3.agent_config() == TD3Config(critic_head_fp32=False)


def test_pytorch_sac_presets_keep_the_single_warm_up_and_the_per_episode_draw():
    for preset in ("pytorch-sac", "pytorch-sac-fast"):
        config = preset_config(preset, task_id="metaworld/hammer-v3")
        assert config.random_steps == config.learning_starts == 5000
        assert config.task_variation == "per-episode"


def test_learning_starts_follows_the_batch_unless_set():
    config = preset_config("paper", task_id="gym/Pendulum-v1", agent={"batch_size": 64})
    assert config.learning_starts == 64
    assert preset_config("paper", task_id="gym/Pendulum-v1", learning_starts=7).learning_starts == 7
    with pytest.raises(ValueError, match="random_steps must not be negative"):
        preset_config("paper", task_id="gym/Pendulum-v1", random_steps=-1)


def test_the_agent_field_is_typed():
    config = TrainConfig(task_id="gym/Pendulum-v1", algo="sac", agent={"batch_size": 64})
    assert isinstance(config.agent, SACConfig) and config.agent.batch_size == 64
    with pytest.raises(ValueError, match="unknown SACConfig fields"):
        TrainConfig(task_id="gym/Pendulum-v1", agent={"policy_noise": 0.2})
    with pytest.raises(ValueError, match="takes a TD3Config"):
        TrainConfig(task_id="gym/Pendulum-v1", algo="td3", agent=SACConfig())
    assert TrainConfig.from_dict(config.to_dict()) == config


def _help() -> str:
    command = [sys.executable, "-m", "cac_explain", "train", "--help"]
    return subprocess.run(command, capture_output=True, text=True, check=True).stdout


def test_train_help_comes_from_the_dataclasses():
    text = " ".join(_help().split())
    for name in ("--initial-alpha", "--log-std-bounds", "--policy-update-interval",
                 "--first-activation", "--weight-init", "--metaworld-episode-steps",
                 "--critic-head-fp32", "--policy-noise", "--random-steps", "--task-variation",
                 "--dormancy-reset", "--dormancy-reset-interval",
                 "--dormancy-threshold"):  # fmt: skip
        assert name in text
    for preset in PRESETS:
        assert preset in text
    assert "paper: 200 | fast: 200 | pytorch-sac: 500 | pytorch-sac-fast: 500" in text
    assert "paper: 1.0 | fast: 1.0 | pytorch-sac: 0.1 | pytorch-sac-fast: 0.1" in text
    assert "paper: 10000 | fast: 10000 | pytorch-sac: 5000 | pytorch-sac-fast: 5000" in text
    assert (
        "paper: fixed | fast: fixed | pytorch-sac: per-episode | pytorch-sac-fast: per-episode"
        in text
    )
    assert "paper: unset | fast: unset | pytorch-sac: 5000" in text  # learning_starts


def test_train_command_stores_the_ace_values(tmp_path):
    run = tmp_path / "run"
    command = [
        sys.executable, "-m", "cac_explain", "train", "gym/Pendulum-v1", "--preset", "fast",
        "--steps", "300", "--learning-starts", "200", "--eval-episodes", "0",
        "--causal-interval", "100", "--causal-samples", "100", "--hidden", "16,16",
        "--batch-size", "16", "--run", str(run), "--no-progress",
    ]  # fmt: skip
    subprocess.run(command, capture_output=True, check=True)
    agent = json.loads((run / "run.json").read_text())["config"]["agent"]
    assert agent["initial_alpha"] == 1.0 and agent["log_std_bounds"] == "clamp"
    assert agent["policy_update_interval"] == 2 and agent["first_activation"] == "elu"
    assert agent["hidden_sizes"] == [16, 16]


def test_an_option_of_another_algorithm_is_refused(tmp_path):
    command = [sys.executable, "-m", "cac_explain", "train", "gym/Pendulum-v1",
               "--policy-noise", "0.3", "--run", str(tmp_path / "r")]  # fmt: skip
    result = subprocess.run(command, capture_output=True, text=True)
    assert result.returncode == 2
    assert "--policy-noise does not apply to --algo cac" in result.stderr
