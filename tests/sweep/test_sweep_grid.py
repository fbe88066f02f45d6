"""Expanding a sweep command into trials, and everything refused before Ray starts."""

import pytest
import ray

from cac_explain.causal import METHODS
from cac_explain.cli import build_parser, main
from cac_explain.envs import UnknownTaskError
from cac_explain.sweep import expand_grid, parse_set, study_variants


def test_plain_grid_has_one_trial_per_combination():
    trials = expand_grid(
        ["gym/Pendulum-v1", "metaworld/reach-v3"], ["cac", "sac", "td3"], [0, 1, 2], preset="fast"
    )
    assert len(trials) == 18
    assert len({t.trial_id for t in trials}) == 18
    assert trials[0].trial_id == "gym-Pendulum-v1_cac_s0"
    assert trials[0].config().agent.hidden_sizes == (256, 256, 256)  # the fast preset
    assert {t.run_dir for t in trials} == {t.trial_id for t in trials}


def test_overrides_reach_every_trial_config():
    overrides = parse_set(["total_steps=2000", "agent.hidden_sizes=[64,64]", "device=cpu"])
    assert overrides == {"total_steps": 2000, "agent": {"hidden_sizes": [64, 64]}, "device": "cpu"}
    (trial,) = expand_grid(["gym/Pendulum-v1"], ["td3"], [4], overrides=overrides)
    config = trial.config()
    assert (config.total_steps, config.seed, config.algo, config.device) == (2000, 4, "td3", "cpu")
    assert config.agent_config().hidden_sizes == (64, 64)
    assert trial.manifest_entry()["total_steps"] == 2000


def test_nc_i_study_includes_the_paper_values():
    points = {(v.overrides["causal_samples"], v.overrides["causal_interval"]) for v in
              study_variants("nc-i")}  # fmt: skip
    assert (5000, 5000) in points  # Table 1
    assert len(points) == 9
    trials = expand_grid(["gym/Pendulum-v1"], ["cac", "sac"], [0, 1], study="nc-i")
    cac = [t for t in trials if t.algo == "cac"]
    sac = [t for t in trials if t.algo == "sac"]
    assert len(cac) == 9 * 2 and len(sac) == 2  # SAC: one baseline per seed
    assert "gym-Pendulum-v1_cac_nc2500-i10000_s1" in {t.trial_id for t in cac}
    assert {t.config().causal_samples for t in cac} == {2500, 5000, 10000}
    assert all(t.overrides == {} for t in sac)


def test_causal_method_study_follows_methods():
    methods = [v.overrides["causal_method"] for v in study_variants("causal-method")]
    assert methods == [m for m in METHODS if m != "ace"]
    assert {"directlingam", "lingam"} <= set(methods)
    trials = expand_grid(["gym/Pendulum-v1"], ["cac"], [0], study="causal-method")
    assert [t.config().causal_method for t in trials] == methods


@pytest.mark.parametrize(
    ("kwargs", "error", "message"),
    [
        ({"tasks": ["gym/Pendulm-v1"]}, UnknownTaskError, "did you mean"),
        ({"algos": ["ppo"]}, ValueError, "unknown algorithms"),
        ({"overrides": {"causal_sample": 10}}, ValueError, "unknown TrainConfig fields"),
        ({"overrides": {"seed": 3}}, ValueError, "the grid's own axes"),
        ({"overrides": {"causal_interval": 0}}, ValueError, "causal_interval must be positive"),
        ({"overrides": {"agent": {"width": 3}}}, ValueError, "unknown SACConfig fields"),
        ({"study": "nc"}, ValueError, "unknown study"),
        ({"seeds": [0, 0]}, ValueError, "listed twice"),
    ],
)
def test_invalid_grids_are_refused(kwargs, error, message):
    grid = {"tasks": ["gym/Pendulum-v1"], "algos": ["cac"], "seeds": [0], **kwargs}
    with pytest.raises(error, match=message):
        expand_grid(grid.pop("tasks"), grid.pop("algos"), grid.pop("seeds"), **grid)


def test_parse_set_refuses_a_bare_word():
    with pytest.raises(ValueError, match="key=value"):
        parse_set(["total_steps"])


def test_unknown_task_fails_before_ray_starts(tmp_path, capsys):
    out = tmp_path / "sweep"
    args = ["sweep", "--tasks", "gym/Pendulum-v1,metaworld/hamer-v3", "--seeds", "1"]
    assert main([*args, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "unknown task id 'metaworld/hamer-v3'" in err and "metaworld/hammer-v3" in err
    assert not ray.is_initialized()
    assert not out.exists()


def test_cli_choices_come_from_the_registries(capsys):
    parser = build_parser()
    for method in METHODS:
        args = parser.parse_args(
            ["train", "gym/Pendulum-v1", "--run", "r", "--causal-method", method]
        )
        assert args.causal_method == method
    with pytest.raises(SystemExit):
        parser.parse_args(["train", "--run", "r", "--causal-method", "pc"])
    assert "invalid choice: 'pc'" in capsys.readouterr().err
    args = parser.parse_args(["sweep", "--tasks", "gym/Pendulum-v1", "--seeds", "1", "--out", "o",
                              "--study", "causal-method"])  # fmt: skip
    assert args.study == "causal-method"
