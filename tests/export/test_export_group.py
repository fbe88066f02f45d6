"""A group of seeds exported: on the shipped hammer study (three seeds each of CAC and SAC in one
folder), read back with pandas, pypdf, XML and Pillow."""

import io
import json
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pandas as pd
import pytest
from exported_text import exported_text
from PIL import Image
from pypdf import PdfReader
from support.runs import SHIPPED_STUDY, shipped_run

from cac_explain import open_run
from cac_explain.export.formats import GROUP_FORMATS
from cac_explain.export.group import export_group, seed_group

SVG = "{http://www.w3.org/2000/svg}"


@pytest.fixture(scope="module")
def cac():
    return seed_group(shipped_run("cac", 1))


def test_a_runs_group_is_its_task_and_variant_in_its_folder_by_seed(cac):
    assert (cac.task_id, cac.variant, cac.seeds) == ("metaworld/hammer-v3", "cac", [0, 1, 2])
    assert [run.algo for run in cac.runs] == ["cac"] * 3
    sac = seed_group(shipped_run("sac", 2))
    assert sac.variant == "sac" and sac.seeds == [0, 1, 2]
    assert not sac.summary()["weights_applied"] and cac.summary()["weights_applied"]


def test_the_table_holds_each_seeds_weights_and_their_mean_within_its_band(cac):
    table = pd.read_csv(io.BytesIO(export_group(cac.runs[0], "csv")))
    assert list(table.columns) == ["step", "dimension", "mean", "low", "high",
                                   "seed 0", "seed 1", "seed 2"]  # fmt: skip
    assert len(table) == len(cac.timeline.steps) * 4 and table["step"].iloc[-1] == 500_000
    seeds = table[["seed 0", "seed 1", "seed 2"]].to_numpy()
    np.testing.assert_allclose(table["mean"], seeds.mean(axis=1), rtol=1e-12)
    assert (table["low"] <= table["mean"] + 1e-12).all()
    assert (table["mean"] <= table["high"] + 1e-12).all()
    # Each seed column is that run's own timeline.
    own = open_run(shipped_run("cac", 2)).timeline.set_index("step")["weights[gripper effort]"]
    gripper = table[table["dimension"] == "gripper effort"].set_index("step")["seed 2"]
    np.testing.assert_allclose(gripper, own.loc[gripper.index])


def test_json_names_the_group_and_its_stages_and_no_path_of_this_machine(cac):
    data = export_group(cac.runs[0], "json")
    document = json.loads(data)
    assert document["group"]["runs"] == [f"hammer-v3-cac-s{seed}" for seed in range(3)]
    assert [s["seeds_showing"] for s in document["stages"]] == [
        stage.seeds_showing for stage in cac.stages
    ]
    assert str(SHIPPED_STUDY.parent) not in data.decode()


@pytest.mark.parametrize("fmt", GROUP_FORMATS)
def test_no_group_export_holds_a_path_of_the_machine_that_made_it(cac, tmp_path, fmt):
    text = exported_text(export_group(cac, fmt, tmp_path / f"group.{fmt}"))
    for local in {str(SHIPPED_STUDY.parent), str(SHIPPED_STUDY.parent.resolve())}:
        assert local not in text


def test_the_text_counts_each_change_in_k_of_3_seeds(cac):
    lines = export_group(cac.runs[0], "txt").decode().splitlines()
    assert lines[0] == "metaworld/hammer-v3 cac: 3 seeds (0, 1, 2)"
    assert len(lines) == 1 + len(cac.stages)
    assert all(line.endswith(" of 3 seeds") for line in lines[2:])


def test_the_figure_marks_each_stage_with_its_seed_count_in_every_format(cac):
    svg = ET.fromstring(export_group(cac.runs[0], "svg"))
    texts = {"".join(node.itertext()).strip() for node in svg.iter(f"{SVG}text")}
    counts = {f"{stage.seeds_showing}/3" for stage in cac.stages[1:]}
    assert counts <= texts and "each seed" in texts
    assert any("mean of 3 seeds" in text for text in texts)
    pdf = export_group(cac.runs[0], "pdf", size="double")
    assert len(PdfReader(io.BytesIO(pdf)).pages) == 1
    png = Image.open(io.BytesIO(export_group(cac.runs[0], "png")))
    assert png.width == round(3.5 * 300)
    recorded = ET.fromstring(export_group(shipped_run("sac", 0), "svg"))
    assert any("not applied" in "".join(n.itertext()) for n in recorded.iter(f"{SVG}text"))


def test_a_run_alone_is_a_group_of_one_that_exports_refuse_as_the_server_does(tmp_path):
    alone = tmp_path / "alone" / "hammer-v3-cac-s0"
    shutil.copytree(shipped_run("cac"), alone, ignore=shutil.ignore_patterns("rollouts"))
    assert seed_group(alone).seeds == [0]
    command = [sys.executable, "-m", "cac_explain", "export", str(alone), "--what", "group"]
    wrong = subprocess.run([*command, "--format", "mp4"], capture_output=True, text=True)
    assert wrong.returncode == 2 and "group exports as pdf" in wrong.stderr
    # No "mean of 1 seeds": the dashboard lists no group of one seed, and the export says why.
    for fmt in ("txt", "pdf"):
        alone_group = subprocess.run([*command, "--format", fmt, "--out", "-"],
                                     capture_output=True, text=True)  # fmt: skip
        assert alone_group.returncode == 2 and not alone_group.stdout
        assert alone_group.stderr == (
            "cac-explain export: a group needs 2 seeds or more with a causal interval, as the "
            "dashboard's seeds card does; metaworld/hammer-v3 cac has hammer-v3-cac-s0 here "
            "(export the run itself with --what timeline)\n"
        )
