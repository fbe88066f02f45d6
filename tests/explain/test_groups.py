"""A task's runs over seeds as a group: mean weights with a band, and stages counted across
seeds ("in k of n seeds"), on runs with planted stages written through the real RunWriter."""

import dataclasses
import re

import numpy as np
import pytest
from planted_timelines import write_staged_run
from support.runs import HAMMER_STAGE_WEIGHTS

from cac_explain.explain.groups import (
    group_stages,
    group_timeline,
    median_seed,
    seed_series,
)
from cac_explain.explain.stages import detect_stages
from cac_explain.runs import open_run

NAMES = ["end-effector dx", "end-effector dy", "end-effector dz", "gripper effort"]


def staged_seeds(tmp_path, lengths_per_seed, stage_weights=HAMMER_STAGE_WEIGHTS):
    return [
        seed_series(
            open_run(write_staged_run(tmp_path / f"s{seed}", stage_weights, lengths, seed=seed))
        )
        for seed, lengths in enumerate(lengths_per_seed)
    ]


def test_every_seed_shows_the_planted_changes(tmp_path):
    seeds = staged_seeds(tmp_path, [(8, 14, 10)] * 3)
    stages = group_stages(seeds, NAMES)
    assert [s.start_step for s in stages] == [0, 40_000, 110_000]  # as detect_stages says
    assert stages[0].seeds_showing is None and stages[0].leading is None
    # Fig. 1's story: the gripper gives way to the end-effector, then takes over again.
    assert stages[1].leading == "gripper effort" and stages[1].change[1] < stages[1].change[0]
    assert stages[2].leading == "gripper effort" and stages[2].change[1] > stages[2].change[0]
    assert [s.seeds_showing for s in stages[1:]] == [3, 3]
    assert stages[1].sentence.endswith("in 3 of 3 seeds")
    # One seed's group has that seed's own stages.
    alone = group_stages(seeds[:1], NAMES)
    assert [s.start_step for s in alone[1:]] == list(seeds[0].stage_starts)
    assert re.search(r"gripper effort falls from 1\.\d\d to 0\.\d\d", stages[1].sentence)


def test_a_seed_without_the_change_is_not_counted(tmp_path):
    seeds = staged_seeds(tmp_path, [(8, 14, 10)] * 2)
    flat = np.tile(HAMMER_STAGE_WEIGHTS[1], (32, 1))  # one seed stays in the middle stage
    seeds += staged_seeds(tmp_path / "flat", [(32,)], stage_weights=flat[:1])
    seeds[2] = dataclasses.replace(seeds[2], run_id="flat")
    stages = group_stages(seeds, NAMES)
    assert [s.seeds_showing for s in stages[1:]] == [2, 2]
    assert stages[1].sentence.endswith("in 2 of 3 seeds")


def test_a_change_far_from_the_groups_is_not_counted(tmp_path):
    # Seed 2 changes 12 intervals (60k steps) later than the others: not the same change.
    seeds = staged_seeds(tmp_path, [(8, 14, 10), (8, 14, 10), (20, 6, 6)])
    stages = group_stages(seeds, NAMES, tolerance=10_000)
    assert stages[1].seeds_showing == 2


def test_the_band_holds_the_mean_and_narrows_with_agreeing_seeds(tmp_path):
    seeds = staged_seeds(tmp_path, [(8, 14, 10)] * 3)
    timeline = group_timeline(seeds)
    assert timeline.per_seed.shape == (3, 32, 4) and timeline.level == 0.9
    assert np.all(timeline.low <= timeline.mean) and np.all(timeline.mean <= timeline.high)
    np.testing.assert_allclose(timeline.mean, timeline.per_seed.mean(axis=0))
    assert 0 < np.mean(timeline.high - timeline.low) < 0.15  # noise sd 0.05 per seed
    one = group_timeline(seeds[:1])
    np.testing.assert_array_equal(one.low, one.high)  # one seed: no spread to show
    shorter = dataclasses.replace(
        seeds[1], steps=seeds[1].steps[:20], weights=seeds[1].weights[:20]
    )
    assert len(group_timeline([seeds[0], shorter]).steps) == 20  # the steps all seeds have


def test_the_median_seed_is_chosen_by_final_success_then_return(tmp_path):
    seeds = staged_seeds(tmp_path, [(8, 14, 10)] * 3)

    def evaluated(one, run_id, success, mean_return):
        """The seed with a last evaluation of this success rate and return."""
        values = {
            "success_rate": np.array([0.0, success]),
            "mean_return": np.array([0.0, mean_return]),
        }
        return dataclasses.replace(
            one, run_id=run_id, eval_steps=np.array([5000, 10_000]), eval_values=values
        )

    ranked = [
        evaluated(seeds[0], "low", 0.1, 5.0),
        evaluated(seeds[1], "high", 0.9, 1.0),
        evaluated(seeds[2], "mid", 0.5, 0.0),
    ]
    assert median_seed(ranked).run_id == "mid"
    tied = [evaluated(s, s.run_id, 0.5, s.final("mean_return")) for s in ranked[:2]]
    # Equal success: return decides the order; of two seeds the lower one is the median.
    assert median_seed(tied).run_id == "high"
    # Final success as `compare` scores it, the mean over the last 10 % of the budget, not the
    # last evaluation alone: by the last one "late" (0 then 1) would be the highest seed.
    window = np.array([9500, 10_000])

    def scored(one, run_id, successes):
        values = {"success_rate": np.array(successes), "mean_return": np.zeros(2)}
        return dataclasses.replace(one, run_id=run_id, eval_steps=window, eval_values=values)

    windowed = [scored(seeds[0], "late", [0.0, 1.0]), scored(seeds[1], "steady", [0.6, 0.6]),
                scored(seeds[2], "low", [0.2, 0.2])]  # fmt: skip
    assert windowed[0].final("success_rate") == 0.5
    assert median_seed(windowed).run_id == "late"
    with pytest.raises(ValueError, match="at least one run"):
        median_seed([])


def test_group_members_are_one_task_and_variant_ordered_by_seed(tmp_path):
    from cac_explain.explain.groups import group_members

    runs = [open_run(write_staged_run(tmp_path / f"s{seed}", seed=seed)) for seed in (2, 0, 1)]
    ids = ["two", "zero", "one"]
    (group,) = group_members(runs, ids)
    assert [runs[i].seed for i in group.members] == [0, 1, 2]
    assert group.task_id == runs[0].task_id and re.fullmatch(r"[0-9a-f]{12}", group.id)
    # The id names the task and variant, not the runs: the same from another listing order.
    (again,) = group_members(runs[::-1], ids[::-1])
    assert again.id == group.id
    assert group_members(runs, ids, min_runs=4) == []


SMALL_JUMP = np.array([[1.0, 1.0, 1.0, 1.0], [1.08, 0.98, 0.96, 0.98]])


def test_group_boundaries_face_the_same_noise_test_as_a_runs(tmp_path):
    """A 0.08 move that each seed's intervals (sd 0.3) explain is no stage of one seed, and none
    of the group; intervals of sd 0.01 keep it in both. One seed's group is cut exactly as
    `detect_stages` cuts that run, so the run and its checks share one numbering."""
    kwargs = {"stage_lengths": (12, 12), "noise": 0.004, "with_eval": False}
    for interval_sd, stages_expected in ((0.3, 1), (0.01, 2)):
        paths = [
            write_staged_run(tmp_path / f"sd{interval_sd}-s{seed}", SMALL_JUMP, seed=seed,
                             interval_sd=interval_sd, **kwargs)
            for seed in range(3)
        ]  # fmt: skip
        runs = [open_run(path) for path in paths]
        for run in runs:
            own = detect_stages(run)
            alone = group_stages([seed_series(run)], NAMES)
            assert [(s.start_step, s.end_step) for s in alone] == [
                (s.start_step, s.end_step) for s in own
            ]
            assert len(own) == stages_expected
        assert len(group_stages([seed_series(run) for run in runs], NAMES)) == stages_expected
