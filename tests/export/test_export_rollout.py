"""Rollout videos, the stage filmstrip and the env_step recording, from a real tiny run; and
no export of it (of any kind) holds a path of the machine that wrote it."""

import io
from pathlib import Path

import imageio_ffmpeg
import numpy as np
import pytest
import rerun as rr
from exported_text import exported_text
from PIL import Image
from rerun.chunk import RrdReader

from cac_explain import open_run
from cac_explain.cli import main
from cac_explain.compare import compare_runs
from cac_explain.explain import detect_stages
from cac_explain.export import FORMATS, export
from cac_explain.export.comparison_figures import COMPARISON_TABLES, export_comparison
from cac_explain.export.figures import FIGURE_FORMATS
from cac_explain.export.filmstrip import export_filmstrip
from cac_explain.export.tables import TABLE_FORMATS
from cac_explain.export.video import FrameComposer, Panel, export_rollout
from cac_explain.rendering import RolloutCache
from cac_explain.training import Trainer, preset_config

FRAMES = 10  # rollouts cut short: rendering, not the episode, is what is under test


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    config = preset_config(
        "paper", task_id="metaworld/reach-v3", algo="cac", total_steps=200, learning_starts=50,
        random_steps=50,
        causal_interval=50, causal_samples=50, eval_every=100, eval_episodes=1,
        checkpoint_every=100, train_log_every=50,
        agent={"hidden_sizes": [16, 16], "batch_size": 16},
    )  # fmt: skip
    path = tmp_path_factory.mktemp("rollout") / "run"
    Trainer(config, path).run()
    cache = RolloutCache(path)
    for step, _ in open_run(path).checkpoints:
        cache.record(step, max_steps=FRAMES)
    return open_run(path)


def gif_frames(data):
    return Image.open(io.BytesIO(data)).n_frames


def test_mp4_has_a_frame_per_step(run, tmp_path):
    path = export_rollout(run, "mp4", tmp_path / "rollout.mp4", step=100)
    frames, _ = imageio_ffmpeg.count_frames_and_secs(str(path))
    assert frames == FRAMES


def test_gif_has_every_second_frame_and_the_panel(run):
    data = export_rollout(run, "gif")
    assert gif_frames(data) == FRAMES // 2
    image = Image.open(io.BytesIO(data))
    assert image.width > 320 and image.width % 16 == 0 and image.height % 16 == 0


def test_rollout_rrd_has_frames_on_env_step_and_weights_on_train_step(run, tmp_path):
    path = export(run, "rollout", "rrd", tmp_path / "rollout.rrd", step=200)
    columns = {}
    for chunk in RrdReader(path).store().stream():
        for name, values in chunk.to_record_batch().to_pydict().items():
            columns.setdefault((str(chunk.entity_path), name), []).extend(values)
    assert columns[("/rollout/frame", "env_step")] == list(range(FRAMES))
    blobs = columns[("/rollout/frame", "EncodedImage:blob")]
    assert bytes(blobs[0][0])[:2] == b"\xff\xd8"  # JPEG
    dx = f"/rollout/actions/{rr.escape_entity_path_part(run.action_names[0])}"
    assert len(columns[(dx, "Scalars:scalars")]) == FRAMES
    assert ("/rollout/reward", "env_step") in columns
    weights = f"/weights/{rr.escape_entity_path_part(run.action_names[0])}"
    assert columns[(weights, "train_step")] == run.timeline["step"].tolist()


def test_filmstrip_as_figure_and_as_gif(run):
    stages = detect_stages(run)
    png = Image.open(io.BytesIO(export_filmstrip(run, "png")))
    assert png.info["dpi"] == pytest.approx((300, 300), abs=0.01)
    assert gif_frames(export_filmstrip(run, "gif")) == FRAMES * len(stages)


def test_rollout_command(run, tmp_path, capsys):
    out = tmp_path / "r.gif"
    argv = ["export", str(run.path), "--what", "rollout", "--format", "gif", "--step"]
    assert main([*argv, "100", "--out", str(out)]) == 0
    assert gif_frames(out.read_bytes()) == FRAMES // 2
    # A step between checkpoints is refused, the nearest named, rather than snapped silently.
    capsys.readouterr()
    assert main([*argv, "150", "--out", str(tmp_path / "between.gif")]) == 2
    assert capsys.readouterr().err == (
        f"cac-explain export: {run.path} has no checkpoint at step 150; the nearest are 100 and "
        "200 (2 checkpoints, 100 to 200)\n"
    )
    assert not (tmp_path / "between.gif").exists()


def test_panel_shows_weights_and_actions():
    composer = FrameComposer(["dx", "grip"], (64, 48), 200)
    frame = Image.new("RGB", (64, 48), (0, 0, 0))
    panel = Panel(title="t", subtitle="s", weights={"dx": 0.5, "grip": 1.5})
    image = composer.compose(frame, panel, np.array([1.0, -1.0]), "footer")
    assert image.size == (272, composer.height) and composer.height >= 48
    pixels = np.asarray(image)
    assert (pixels[:, 64:] != 255).any()  # something was drawn on the panel


# The terms exports need a task with reward terms (reach declares none): their check is in
# test_export_terms.py, on a run with fits; the group's need two seeds: test_export_group.py.
EVERY_EXPORT = [
    (w, f) for w, formats in FORMATS.items() if w not in ("terms", "group") for f in formats
]


@pytest.mark.parametrize(("what", "fmt"), EVERY_EXPORT, ids=[f"{w}.{f}" for w, f in EVERY_EXPORT])
def test_no_export_holds_a_path_of_the_machine_that_made_it(run, tmp_path, what, fmt):
    written = export(run, what, fmt, tmp_path / f"{what}.{fmt}")
    text = exported_text(Path(written))
    for local in {str(run.path.parent), str(run.path.parent.resolve())}:
        assert local not in text


def test_no_comparison_export_holds_a_path_of_the_machine_that_made_it(run, tmp_path):
    written = export_comparison(
        compare_runs([run.path], reps=10), tmp_path, table_formats=TABLE_FORMATS,
        figure_formats=FIGURE_FORMATS,
    )  # fmt: skip
    assert len(written) >= len(COMPARISON_TABLES) * len(TABLE_FORMATS)
    for path in written:
        text = exported_text(path)
        assert str(run.path.parent) not in text and str(run.path.parent.resolve()) not in text
