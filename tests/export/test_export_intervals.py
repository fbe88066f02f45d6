"""A run with bootstrap intervals carries them into every export: tables, the figure, .rrd."""

import io

import numpy as np
import pandas as pd
import pytest
import rerun as rr
from export_sample_runs import N_INTERVALS, write_sample_run
from matplotlib.collections import PolyCollection
from rerun.chunk import RrdReader
from support.runs import METAWORLD_ACTIONS as ACTIONS

from cac_explain import open_run
from cac_explain.export import export, export_rrd
from cac_explain.export.figures import timeline_figure


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    return open_run(write_sample_run(tmp_path_factory.mktemp("ci") / "run", with_intervals=True))


def test_long_and_wide_tables_have_lo_and_hi(run):
    long = pd.read_csv(io.BytesIO(export(run, "timeline", "csv")))
    gripper = long[(long.dimension == "gripper effort") & (long.step == 5000)].iloc[0]
    assert gripper.weight_lo == pytest.approx(gripper.weight - 0.05)
    assert gripper.weight_hi == pytest.approx(gripper.weight + 0.05)
    assert gripper.coefficient_hi == pytest.approx(gripper.coefficient + 0.1)
    hand = long[(long.dimension == "hand y") & (long.step == 5000)].iloc[0]
    assert (hand.coefficient_lo, hand.coefficient_hi) == pytest.approx((-0.3, -0.1))
    wide = pd.read_parquet(io.BytesIO(export(run, "timeline", "parquet", layout="wide")))
    assert {f"weights_lo[{name}]" for name in ACTIONS} <= set(wide.columns)
    assert len(wide) == N_INTERVALS


def test_the_paper_figure_shades_each_weights_interval(run):
    figure = timeline_figure(run)
    bands = [c for c in figure.axes[0].collections if isinstance(c, PolyCollection)]
    # One band per action dimension, besides the stage shading (axvspan is a Rectangle patch).
    assert len(bands) == len(ACTIONS)
    top = max(np.max(band.get_paths()[0].vertices[:, 1]) for band in bands)
    assert figure.axes[0].get_ylim()[1] > top  # the bands fit in the axes
    assert export(run, "timeline", "svg").count(b"<path") > 0


def test_the_recording_carries_the_interval_ends(run, tmp_path):
    path = export_rrd(run, tmp_path / "run.rrd")
    entities = {str(chunk.entity_path) for chunk in RrdReader(path).store().stream()}
    for field in ("weights_lo", "weights_hi", "action_coefficients_lo"):
        assert f"/{field}/{rr.escape_entity_path_part('gripper effort')}" in entities
