"""The Export menu's downloads from a real `cac-explain serve`: each file opens in its reader."""

from __future__ import annotations

import io
import json
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import pandas as pd
import pytest
from PIL import Image

from cac_explain.export.formats import FOLDER_FORMATS, FORMATS, RUN_ONLY_WHATS

RUN_ID = "reach-cac"
EXPORTS = f"/api/runs/{RUN_ID}/exports"
# Exports that encode rendered frames of rollouts (covered by the 409 test below).
RENDERED = {("rollout", fmt) for fmt in FORMATS["rollout"]} | {
    ("stages", fmt) for fmt in ("pdf", "svg", "png", "mp4", "gif")
}
# Formats written as folders (TensorBoard logs) are the command line's only: no download. A group
# has its own route (the served runs' group), not a run's exports.
FILES = [
    (w, f)
    for w, formats in FORMATS.items()
    if w not in RUN_ONLY_WHATS
    for f in formats
    if f not in FOLDER_FORMATS
]
# The served run's task declares no reward terms: what its terms exports give is checked below.
TERMS = {("terms", fmt) for fmt in FORMATS["terms"]}
PLAIN = [pair for pair in FILES if pair not in RENDERED and pair not in TERMS]
CONTENT_TYPES = {
    "csv": "text/csv",
    "ace-csv": "text/csv",
    "json": "application/json",
    "parquet": "application/vnd.apache.parquet",
    "txt": "text/plain",
    "pdf": "application/pdf",
    "svg": "image/svg+xml",
    "png": "image/png",
    "rrd": "application/octet-stream",
    "mp4": "video/mp4",
    "gif": "image/gif",
}


def opens_in_its_reader(fmt: str, body: bytes) -> None:
    assert body
    if fmt in ("csv", "ace-csv"):
        assert len(pd.read_csv(io.BytesIO(body))) > 0
    elif fmt == "parquet":
        assert len(pd.read_parquet(io.BytesIO(body))) > 0
    elif fmt == "json":
        json.loads(body)
    elif fmt == "txt":
        assert body.decode().strip()
    elif fmt == "pdf":
        assert body.startswith(b"%PDF")
    elif fmt == "svg":
        assert ElementTree.fromstring(body).tag.endswith("svg")
    elif fmt in ("png", "gif"):
        with Image.open(io.BytesIO(body)) as image:
            assert image.format == fmt.upper()
            image.verify()
    elif fmt == "mp4":
        assert body[4:8] == b"ftyp"
    else:
        assert fmt == "rrd"


def test_the_list_is_every_what_and_format_of_the_exporter(server):
    reply = server.get(EXPORTS)
    assert reply.status == 200
    options = reply.json()
    pairs = [(o["what"], o["format"]) for o in options]
    assert sorted(pairs) == sorted(FILES) and len(pairs) == len(FILES)
    # The page's Export menu entries first, heading by heading, each with its label and sizes.
    menu = [o for o in options if o["menu"]]
    assert options[: len(menu)] == menu
    assert list(dict.fromkeys(o["menu"] for o in menu)) == [
        "Paper figure",
        "Timeline data",
        "Metrics",
        "Stages",
        "Rerun",
    ]
    assert [(o["format"], o["sizes"]) for o in menu[:3]] == [
        ("pdf", ["single", "double"]),
        ("svg", ["single", "double"]),
        ("png", ["single", "double"]),
    ]
    assert all(o["label"] for o in menu) and not any(o["label"] for o in options[len(menu) :])
    timeline_csv = options[pairs.index(("timeline", "csv"))]
    assert timeline_csv["url"] == f"{EXPORTS}/timeline.csv"
    assert timeline_csv["filename"] == "reach-cac-timeline.csv"
    assert {(o["what"], o["format"]) for o in options if o["needs_rendering"]} == RENDERED


@pytest.mark.parametrize(("what", "fmt"), PLAIN, ids=[f"{w}.{f}" for w, f in PLAIN])
def test_each_export_downloads_as_a_file_its_reader_opens(server, what, fmt):
    reply = server.get(f"{EXPORTS}/{what}.{fmt}")
    assert reply.status == 200, reply.body[:300]
    assert reply.headers["content-type"].split(";")[0] == CONTENT_TYPES[fmt]
    name = "reach-cac-causal_weight.csv" if fmt == "ace-csv" else f"reach-cac-{what}.{fmt}"
    assert reply.headers["content-disposition"].startswith(f'attachment; filename="{name}"')
    opens_in_its_reader(fmt, reply.body)


def test_a_run_without_reward_terms_exports_their_header_and_refuses_their_figure(server):
    table = server.get(f"{EXPORTS}/terms.csv")
    assert table.status == 200
    frame = pd.read_csv(io.BytesIO(table.body))
    assert frame.empty and {"step", "term", "dimension", "weight"} <= set(frame.columns)
    figure = server.get(f"{EXPORTS}/terms.pdf")
    assert figure.status == 422
    assert "no reward-term fits to draw" in json.dumps(figure.json()["detail"])


def test_double_column_figures_are_twice_as_wide_and_named_so(server):
    widths, names = [], []
    for size in ("single", "double"):
        reply = server.get(f"{EXPORTS}/timeline.png?size={size}")
        with Image.open(io.BytesIO(reply.body)) as image:
            widths.append(image.width)
        names.append(reply.headers["content-disposition"])
    assert widths[1] == pytest.approx(2 * widths[0], rel=0.01)
    assert 'filename="reach-cac-timeline.png"' in names[0]
    assert 'filename="reach-cac-timeline-double.png"' in names[1]


@pytest.mark.parametrize(
    ("path", "status", "says"),
    [
        ("/timeline.docx", 404, "timeline exports as csv"),
        ("/rollout.csv", 404, "rollout exports as mp4"),
        ("/movie.mp4", 404, "no export 'movie'"),
        ("/timeline.tensorboard", 404, "(a folder: `cac-explain export RUN --format tensorboard"),
        ("/timeline.png?size=triple", 422, "single"),
        ("/timeline.csv?step=200", 422, "step picks a rollout's checkpoint"),
        ("/rollout.mp4?step=300", 404, "no checkpoint at step 300"),
    ],
)
def test_bad_requests_say_what_was_wrong(server, path, status, says):
    reply = server.get(EXPORTS + path)
    assert reply.status == status
    assert says in json.dumps(reply.json()["detail"])


def test_unknown_run_is_404(server):
    reply = server.get("/api/runs/no-such-run/exports/timeline.csv")
    assert reply.status == 404 and "no run 'no-such-run'" in reply.json()["detail"]


def test_rollouts_answer_409_until_rendered_then_download(start_server, trained_run, tmp_path):
    # A copy without the rollouts other tests (the browser's) may have rendered into the run.
    run = Path(
        shutil.copytree(trained_run, tmp_path / RUN_ID, ignore=shutil.ignore_patterns("rollouts"))
    )
    server = start_server(run)
    for path in ("/rollout.mp4", "/rollout.gif?step=200", "/rollout.rrd", "/stages.png"):
        reply = server.get(EXPORTS + path)
        assert reply.status == 409, (path, reply.body[:300])
        assert "not rendered at 320x240 yet; render it first" in reply.json()["detail"]
    assert "cac-explain export" in server.get(f"{EXPORTS}/rollout.mp4?size=double").json()["detail"]

    # What the scene panel's background job does, cut to a few steps to stay quick; in a
    # process of its own, which picks the off-screen GL backend before MuJoCo loads.
    def render(step: int) -> None:
        command = ["render", run, "--step", str(step), "--max-steps", "8"]
        subprocess.run([sys.executable, "-m", "cac_explain", *map(str, command)], check=True)

    render(400)
    for fmt in ("mp4", "gif", "rrd"):
        reply = server.get(f"{EXPORTS}/rollout.{fmt}?step=400")
        assert reply.status == 200, reply.body[:300]
        assert reply.headers["content-type"] == CONTENT_TYPES[fmt]
        # The download names the checkpoint it shows.
        assert f'filename="reach-cac-rollout-400.{fmt}"' in reply.headers["content-disposition"]
        opens_in_its_reader(fmt, reply.body)
    # The filmstrip shows, per stage, the latest checkpoint at or before the stage's end.
    for stage in server.get(f"/api/runs/{RUN_ID}/stages").json()["stages"]:
        shown = max([s for s in (200, 400) if s <= stage["end_step"]], default=200)
        if shown != 400:
            render(shown)
    reply = server.get(f"{EXPORTS}/stages.png")
    assert reply.status == 200, reply.body[:300]
    opens_in_its_reader("png", reply.body)
