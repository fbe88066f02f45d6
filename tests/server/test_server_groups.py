"""/api/groups: a real `cac-explain serve` of three seeds of a planted hammer run and one run of
another algorithm; the group's bands, per-seed lines, stages across seeds and median seed."""

import pytest
from support.runs import staged_seed_run
from support.server import Server


@pytest.fixture(scope="module")
def study_folder(tmp_path_factory):
    folder = tmp_path_factory.mktemp("study")
    for seed in range(3):
        staged_seed_run(folder / f"hammer-cac-s{seed}", seed=seed)
    staged_seed_run(folder / "hammer-sac-s0", algo="sac", seed=9)
    return folder


@pytest.fixture(scope="module")
def study(study_folder):
    with Server(study_folder) as server:
        yield server


def test_the_seeds_of_a_variant_form_a_group_and_a_lone_run_none(study):
    groups = study.get("/api/groups").json()
    assert len(groups) == 1
    group = groups[0]
    assert group["task_id"] == "metaworld/hammer-v3" and group["variant"] == "cac"
    assert group["seeds"] == [0, 1, 2] and len(group["run_ids"]) == 3
    assert group["median_run_id"] in group["run_ids"]


def test_the_group_view_has_bands_seeds_and_stages_across_seeds(study):
    group = study.get("/api/groups").json()[0]
    view = study.get(f"/api/groups/{group['id']}").json()
    assert view["group"] == group and view["level"] == 0.9
    gripper = "gripper effort"
    assert len(view["steps"]) == 32
    bands = zip(view["low"][gripper], view["mean"][gripper], view["high"][gripper], strict=True)
    assert all(low <= mean <= high for low, mean, high in bands)
    assert set(view["per_seed"]) == set(group["run_ids"])
    assert [stage["seeds_showing"] for stage in view["stages"]] == [None, 3, 3]
    assert view["stages"][1]["sentence"].endswith("in 3 of 3 seeds")
    assert view["stages"][1]["leading"] == gripper
    success = view["progress"]["success_rate"]
    assert len(success["steps"]) == 16 and success["low"][-1] <= success["mean"][-1]


def test_an_unknown_group_is_a_clear_404(study):
    reply = study.get("/api/groups/0123456789ab")
    assert reply.status == 404 and "no group '0123456789ab'" in reply.detail
    assert study.get("/api/groups/not-an-id").status == 422


def test_the_group_downloads_as_the_command_line_exports_it(study, study_folder):
    """The seeds card's files: what `cac-explain export RUN --what group` writes for a run of
    the group, named after the group; a format it has not, or a group not served, is a 404."""
    from cac_explain.export.group import export_group

    group = study.get("/api/groups").json()[0]
    base = f"/api/groups/{group['id']}/export"
    table = study.get(f"{base}.csv")
    assert table.status == 200 and table.headers["content-type"].startswith("text/csv")
    assert 'filename="metaworld-hammer-v3-cac-seeds.csv"' in table.headers["content-disposition"]
    assert table.body == export_group(study_folder / "hammer-cac-s1", "csv")
    text = study.get(f"{base}.txt").body.decode()
    assert text.startswith("metaworld/hammer-v3 cac: 3 seeds (0, 1, 2)\n")
    wide = study.get(f"{base}.pdf?size=double")
    assert (
        wide.body.startswith(b"%PDF") and "seeds-double.pdf" in wide.headers["content-disposition"]
    )
    missing = study.get(f"{base}.mp4")
    assert missing.status == 404 and "a group exports as pdf" in missing.detail
    assert study.get("/api/groups/0123456789ab/export.csv").status == 404
    assert study.get(f"{base}.png?size=huge").status == 422


def test_the_shipped_studys_group_counts_its_training_episodes_between_evaluations():
    """Beside the evaluations (one episode repeated each, under the study's fixed configuration)
    the group carries the training episodes' success since each evaluation: the mean over seeds
    of what each run's records count."""
    import numpy as np
    from support.runs import SHIPPED_STUDY

    from cac_explain import open_run
    from cac_explain.runs.episodes import success_between

    with Server(SHIPPED_STUDY) as server:
        group = next(g for g in server.get("/api/groups").json() if g["variant"] == "cac")
        view = server.get(f"/api/groups/{group['id']}").json()
    band = view["progress"]["training_success"]
    per_seed = []
    for path in sorted(SHIPPED_STUDY.glob("hammer-v3-cac-s*")):
        run = open_run(path)
        per_seed.append(success_between(run.training_episodes(), np.asarray(band["steps"])))
    assert len(per_seed) == len(group["run_ids"]) >= 2
    np.testing.assert_allclose(band["mean"], np.mean(per_seed, axis=0), atol=1e-12)
    assert 0 < max(band["mean"]) < 1
    # The post hoc success over seeds at every checkpoint, with the seeds' range.
    for protocol in ("stochastic", "held-out"):
        posthoc = view["progress"][f"posthoc_{protocol.replace('-', '_')}"]
        checkpoints = open_run(next(SHIPPED_STUDY.glob("hammer-v3-cac-s*"))).checkpoints
        assert posthoc["steps"] == [step for step, _ in checkpoints]  # every one evaluated
        rates = []
        for path in sorted(SHIPPED_STUDY.glob("hammer-v3-cac-s*")):
            episodes = open_run(path).posthoc_evaluations.query("protocol == @protocol")
            rates.append(episodes.groupby("step")["success"].mean().astype(float).to_numpy())
        np.testing.assert_allclose(posthoc["mean"], np.mean(rates, axis=0), atol=1e-12)
        np.testing.assert_allclose(posthoc["low"], np.min(rates, axis=0), atol=1e-12)
        np.testing.assert_allclose(posthoc["high"], np.max(rates, axis=0), atol=1e-12)
    assert view["interval"] == "seeds' range"
