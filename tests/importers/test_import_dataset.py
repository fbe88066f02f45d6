"""Logs of transitions as runs: a planted two-stage log whose answer is known (the reward follows
action 0, then action 1), the same log as .npz, .csv and .parquet (streamed in chunks smaller
than a window), grouped windows, reward terms, hostile files refused with nothing written, and
the run served."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
from support.server import Server

from cac_explain import open_run
from cac_explain.cli import main
from cac_explain.importers.dataset import Columns, DatasetFormatError, import_dataset

WINDOW = 1000
WINDOWS = 6


def planted_log(seed: int = 0) -> dict[str, np.ndarray]:
    """6000 transitions: 3 state and 3 action dimensions, the reward 1.5 a0 (plus a state part)
    for the first half and 1.5 a1 for the second, Laplace noise; as two reward terms."""
    rng = np.random.default_rng(seed)
    n = WINDOW * WINDOWS
    observations = rng.normal(size=(n, 3))
    actions = rng.uniform(-1, 1, size=(n, 3))
    first = np.arange(n) < n // 2
    drive = np.where(first, 1.5 * actions[:, 0], 0.0)
    other = np.where(first, 0.0, 1.5 * actions[:, 1]) - 0.5 * observations[:, 1]
    noise = rng.laplace(scale=0.1, size=n)
    return {
        "observations": observations, "actions": actions, "rewards": drive + other + noise,
        "term_drive": drive, "term_other": other + noise,
    }  # fmt: skip


def as_table(log: dict[str, np.ndarray]) -> pd.DataFrame:
    table = {f"obs_s{i}": log["observations"][:, i] for i in range(3)}
    table.update({f"act_a{i}": log["actions"][:, i] for i in range(3)})
    table.update({"reward": log["rewards"], "term_drive": log["term_drive"],
                  "term_other": log["term_other"]})  # fmt: skip
    return pd.DataFrame(table)


def top_dimension(run) -> list[int]:
    columns = [f"weights[{name}]" for name in run.action_names]
    return run.timeline[columns].to_numpy().argmax(axis=1).tolist()


def test_a_planted_log_shows_its_two_stages_and_the_terms_their_own_dimension(tmp_path):
    np.savez(tmp_path / "log.npz", **planted_log())
    run = open_run(import_dataset(tmp_path / "log.npz", tmp_path / "run", window=WINDOW))
    assert run.timeline["step"].tolist() == [WINDOW * (i + 1) for i in range(WINDOWS)]
    assert top_dimension(run) == [0, 0, 0, 1, 1, 1]
    assert not run.trained_here and not run.weights_applied and run.checkpoints == []
    assert "no policy" in run.provenance and run.causal_interval == WINDOW
    assert run.action_names == ["action 0", "action 1", "action 2"]
    terms = run.term_weights
    drive = terms[(terms["term"] == "drive") & (terms["step"] == WINDOW)]
    assert drive.loc[drive["weight"].idxmax(), "dimension"] == "action 0"
    assert run.reward_terms["names"] == ["drive", "other"]


def test_the_same_log_as_csv_and_parquet_read_in_chunks_gives_the_same_weights(tmp_path):
    log = planted_log()
    np.savez(tmp_path / "log.npz", **log)
    as_table(log).to_csv(tmp_path / "log.csv", index=False)
    as_table(log).to_parquet(tmp_path / "log.parquet", row_group_size=500)
    paths = [tmp_path / f"log.{suffix}" for suffix in ("npz", "csv", "parquet")]
    runs = [
        open_run(import_dataset(path, tmp_path / path.suffix[1:], window=WINDOW, chunk_rows=700))
        for path in paths
    ]
    weights = [run.timeline.filter(like="weights[").to_numpy() for run in runs]
    np.testing.assert_allclose(weights[1], weights[0], atol=1e-9)
    np.testing.assert_allclose(weights[2], weights[0], atol=1e-9)
    assert runs[1].action_names == ["a0", "a1", "a2"] and runs[1].observation_names[0] == "s0"


def test_windows_grouped_by_an_epoch_column_are_stored_at_its_values(tmp_path):
    table = as_table(planted_log())
    table["epoch"] = np.repeat(np.arange(WINDOWS) * 10, WINDOW)
    table.to_csv(tmp_path / "log.csv", index=False)
    run = open_run(import_dataset(tmp_path / "log.csv", tmp_path / "run", group_by="epoch",
                                  chunk_rows=1500))  # fmt: skip
    assert run.timeline["step"].tolist() == [0, 10, 20, 30, 40, 50]
    assert run.step_unit == "epoch (the data's groups)"
    assert top_dimension(run) == [0, 0, 0, 1, 1, 1]
    table["epoch"] = table["epoch"].to_numpy()[::-1]
    table.to_csv(tmp_path / "backwards.csv", index=False)
    with pytest.raises(DatasetFormatError, match="epoch must increase"):
        import_dataset(tmp_path / "backwards.csv", tmp_path / "backwards", group_by="epoch")


@pytest.mark.parametrize(
    ("write", "message"),
    [
        (
            lambda log, path: np.savez(
                path,
                **{
                    **log,
                    "rewards": np.where(
                        np.arange(len(log["rewards"])) == 4321, np.nan, log["rewards"]
                    ),
                },
            ),
            "1 values are NaN, inf or empty, the first in row 4321 column 'rewards'",
        ),
        (
            lambda log, path: np.savez(path, **{**log, "actions": log["actions"][:-5]}),
            "arrays of different lengths",
        ),
        (
            lambda log, path: np.savez(
                path, **{**log, "rewards": np.array([object()] * len(log["rewards"]), dtype=object)}
            ),
            "allow_pickle=False",
        ),
        (
            lambda log, path: np.savez(path, states=log["observations"], **log),
            "observations could be 'observations' or 'states'",
        ),
    ],
    ids=["nan-reward", "lengths", "pickle", "ambiguous"],
)
def test_a_hostile_file_is_refused_in_one_line_with_nothing_written(tmp_path, write, message):
    write(planted_log(), tmp_path / "bad.npz")
    with pytest.raises(DatasetFormatError, match=message) as refused:
        import_dataset(tmp_path / "bad.npz", tmp_path / "run", window=WINDOW)
    assert "\n" not in str(refused.value)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.npz"]  # no run, no staging


def test_the_command_imports_and_names_what_is_wrong(tmp_path, capsys):
    as_table(planted_log()).to_csv(tmp_path / "log.csv", index=False)
    assert main(["import-dataset", str(tmp_path / "log.csv"), str(tmp_path / "run"),
                 "--window", str(WINDOW), "--no-progress"]) == 0  # fmt: skip
    assert capsys.readouterr().out.strip() == str(tmp_path / "run")
    assert main(["import-dataset", str(tmp_path / "log.csv"), str(tmp_path / "run2"),
                 "--task", "gym/Hopper-v5"]) == 2  # fmt: skip
    assert "gym/Hopper-v5 has 11 observation and 3 action dimensions; the file has 3 and 3" in (
        capsys.readouterr().err
    )
    assert Columns.parse("observations=s_,rewards=r") == Columns(observations="s_", rewards="r")
    with pytest.raises(DatasetFormatError, match="FIELD=NAME"):
        Columns.parse("episodes=e")


def test_an_imported_log_is_served_with_its_weights_and_stages(tmp_path):
    np.savez(tmp_path / "log.npz", **planted_log())
    import_dataset(tmp_path / "log.npz", tmp_path / "runs" / "log", window=WINDOW)
    with Server(tmp_path / "runs") as server:
        (summary,) = server.get("/api/runs").json()
        assert "no policy" in summary["provenance"]
        timeline = server.get(f"/api/runs/{summary['id']}/timeline").json()
        assert timeline["step_unit"] == "transitions (the data's order)"
        assert timeline["steps"] == [WINDOW * (i + 1) for i in range(WINDOWS)]
        stages = server.get(f"/api/runs/{summary['id']}/stages")
        assert stages.status == 200 and stages.json()["stages"]


def _reacher_dataset(root, episodes: int = 40, seed: int = 0):
    """A Minari dataset made here on gym Reacher-v5 (50-step episodes) by a policy whose first
    joint's torque is uniform in [0, 1] and whose second is held at 0: the reward's control cost
    (-|a|^2, slope about -1 over [0, 1]) moves with the first action only. Created from episode
    buffers (minari's `create_dataset_from_buffers`; `DataCollector` needs minari's [create]
    extra, jax)."""
    import gymnasium as gym
    import minari
    from minari.data_collector.episode_buffer import EpisodeBuffer

    env = gym.make("Reacher-v5")
    rng = np.random.default_rng(seed)
    buffers = []
    for episode in range(episodes):
        observation, _ = env.reset(seed=1000 + episode)
        observations, actions, rewards, terminations, truncations = [observation], [], [], [], []
        done = False
        while not done:
            action = np.array([rng.uniform(0, 1), 0.0], dtype=np.float32)
            observation, reward, terminated, truncated, _ = env.step(action)
            observations.append(observation)
            actions.append(action)
            rewards.append(reward)
            terminations.append(terminated)
            truncations.append(truncated)
            done = terminated or truncated
        buffers.append(EpisodeBuffer(
            id=episode, seed=1000 + episode, observations=np.array(observations),
            actions=np.array(actions), rewards=rewards, terminations=terminations,
            truncations=truncations,
        ))  # fmt: skip
    minari.create_dataset_from_buffers(
        dataset_id="cac/reacher/first-joint-v0", buffer=buffers, env=env, algorithm_name="planted"
    )
    env.close()
    return root / "cac" / "reacher" / "first-joint-v0"


def test_a_minari_dataset_by_id_or_folder_is_imported_with_the_task_s_names(tmp_path, monkeypatch):
    pytest.importorskip("minari")
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "store"))
    folder = _reacher_dataset(tmp_path / "store")
    by_id = open_run(import_dataset("cac/reacher/first-joint-v0", tmp_path / "by-id",
                                    task_id="gym/Reacher-v5", window=500))  # fmt: skip
    by_folder = open_run(import_dataset(folder, tmp_path / "by-folder", window=500))
    assert by_id.timeline["step"].tolist() == [500, 1000, 1500, 2000]
    np.testing.assert_array_equal(
        by_id.timeline.filter(like="weights[").to_numpy(),
        by_folder.timeline.filter(like="weights[").to_numpy(),
    )
    assert by_id.action_names[0] != "action 0" and "Minari" in by_id.provenance
    # The control cost falls with the first torque; the second is constant (coefficient 0), so
    # ACE's signed softmax weighs the first below 1.
    first, second = (f"action_coefficients[{name}]" for name in by_id.action_names)
    assert (by_id.timeline[first] < -0.5).all() and (by_id.timeline[second] == 0).all()
    assert (by_id.timeline[f"action_coefficients_hi[{by_id.action_names[0]}]"] < 0).all()
    assert top_dimension(by_id) == [1, 1, 1, 1]
    with pytest.raises(DatasetFormatError, match="no columns to name or group by"):
        import_dataset(folder, tmp_path / "grouped", group_by="epoch")


def test_a_minari_dataset_without_the_data_extra_is_named_in_one_line(tmp_path):
    folder = tmp_path / "reacher-dataset"
    (folder / "data").mkdir(parents=True)
    run_dir = tmp_path / "imported"
    code = (
        "import sys; sys.modules['minari'] = None; from cac_explain.cli import main; "
        f"sys.exit(main(['import-dataset', {str(folder)!r}, {str(run_dir)!r}]))"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [
        "cac-explain import-dataset: a Minari dataset needs the [data] extra: "
        "pip install 'cac-explain[data]'"
    ]
    assert not run_dir.exists()
