"""The .rrd recording loads with rerun's own reader, with the timeline on train_step."""

import numpy as np
import pytest
import rerun as rr
from export_sample_runs import N_INTERVALS, write_sample_run
from rerun.chunk import RrdReader
from support.runs import METAWORLD_ACTIONS as ACTIONS

from cac_explain import open_run
from cac_explain.export import export_rrd


def chunks_by_entity(path):
    found = {}
    for chunk in RrdReader(path).store().stream():
        found.setdefault(str(chunk.entity_path), []).append(chunk.to_record_batch().to_pydict())
    return found


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    folder = tmp_path_factory.mktemp("rrd")
    run = open_run(write_sample_run(folder / "run"))
    return run, export_rrd(run, folder / "run.rrd")


def test_rrd_loads_with_the_weights_on_train_step(recording):
    run, path = recording
    (entry,) = RrdReader(path).recordings()
    assert entry.application_id == "cac-explain"
    entities = chunks_by_entity(path)
    for name in ACTIONS:
        rows = [r for r in entities[f"/weights/{rr.escape_entity_path_part(name)}"]
                if "train_step" in r]  # fmt: skip
        (temporal,) = rows
        assert temporal["train_step"] == run.timeline["step"].tolist()
        values = np.concatenate(temporal["Scalars:scalars"])
        np.testing.assert_allclose(values, run.timeline[f"weights[{name}]"])
    assert len(entities) > len(ACTIONS)


def test_rrd_carries_metrics_stages_and_series_names(recording):
    run, path = recording
    entities = chunks_by_entity(path)
    success = next(r for r in entities["/eval/success_rate"] if "train_step" in r)
    assert success["train_step"] == run.metrics["step"].tolist()
    assert "/eval/reward_components/grasp_success" in entities
    assert any(
        "train_step" in r
        for r in entities[f"/train/{rr.escape_entity_path_part('losses[critic]')}"]
    )
    stages = entities["/stages"][0]
    assert len(stages["TextLog:text"]) == 3 and stages["train_step"][0] == 0
    names = next(r for r in entities["/weights/gripper\\ effort"] if "SeriesLines:names" in r)
    assert names["SeriesLines:names"] == [["gripper effort"]]
    assert N_INTERVALS == len(run.timeline)


def test_rrd_as_bytes(recording):
    run, path = recording
    data = export_rrd(run)
    assert isinstance(data, bytes) and data[:4] == path.read_bytes()[:4]
