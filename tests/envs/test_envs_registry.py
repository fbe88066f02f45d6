"""Task ids: the static catalog matches the suites' lists, and unknown ids suggest close ones."""

from __future__ import annotations

import pytest

from cac_explain.envs import UnknownTaskError, list_tasks, make, task_spec
from cac_explain.envs.catalog import CATALOG_PATH, build_catalog, render_catalog
from cac_explain.envs.registry import listed_task_ids


def test_catalog_lists_exactly_the_suites_task_ids() -> None:
    ids = [spec.task_id for spec in list_tasks()]
    assert ids == listed_task_ids()
    assert len(ids) == len(set(ids))
    suites = {spec.suite for spec in list_tasks()}
    assert suites == {"metaworld", "dmc", "gym", "robotics", "panda"}
    assert sum(spec.suite == "metaworld" for spec in list_tasks()) == 100  # 50 dense + 50 sparse


def test_every_catalog_row_is_consistent() -> None:
    for spec in list_tasks():
        assert len(spec.action_names) == spec.action_dim > 0
        assert spec.observation_dim > 0
        assert spec.reward_type in ("dense", "sparse")


@pytest.mark.parametrize(
    ("task_id", "expected"),
    [
        ("metaworld/hammer-v2", "metaworld/hammer-v3"),
        ("hammer-v3", "metaworld/hammer-v3"),
        ("dmc/cheetah-runn", "dmc/cheetah-run"),
        ("gym/HalfCheetah-v9", "gym/HalfCheetah-v5"),
        ("robotics/FetchPush-v2", "robotics/FetchPush-v4"),
        ("mujoco/Walker2d-v5", "gym/Walker2d-v5"),
    ],
)
def test_unknown_id_suggests_the_closest(task_id: str, expected: str) -> None:
    with pytest.raises(UnknownTaskError) as error:
        make(task_id)
    assert expected in error.value.suggestions
    assert expected in str(error.value) and task_id in str(error.value)
    assert isinstance(error.value, KeyError)


def test_unlisted_registered_gym_id_is_described_by_building_it() -> None:
    spec = task_spec("gym/MountainCarContinuous-v0")
    assert (spec.observation_dim, spec.action_dim) == (2, 1)


def test_the_catalog_file_is_what_regenerating_writes() -> None:
    assert render_catalog(list_tasks()) == CATALOG_PATH.read_text()


def test_one_task_of_every_suite_matches_its_env() -> None:
    """The cheap drift check: a change of a suite's spaces or names shows here, not only in the
    slow test of every task."""
    first = {}
    for spec in list_tasks():
        first.setdefault(spec.suite, spec)
    assert build_catalog([spec.task_id for spec in first.values()]) == list(first.values())


@pytest.mark.slow
def test_catalog_matches_every_env_it_describes() -> None:
    assert build_catalog() == list_tasks()
