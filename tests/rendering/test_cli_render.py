"""`cac-explain render`: records and renders the nearest checkpoint's rollout, prints the paths."""

import json

from rendering_runs import write_run

from cac_explain.cli import main


def test_render_prints_where_the_files_are(tmp_path, capsys):
    run = write_run(tmp_path / "run")
    arguments = ["--step", "1400", "--width", "48", "--height", "32", "--max-steps", "6"]
    assert main(["render", str(run), *arguments]) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert result["step"] == 1000 and result["n_frames"] == 6
    frames = sorted(p.name for p in (tmp_path / "run" / "rollouts").rglob("*.jpg"))
    assert frames == [f"{i:06d}.jpg" for i in range(6)] + ["thumbnail.jpg"]
    assert result["frames_dir"].startswith(str(run.resolve()))


def test_render_errors_are_one_line(tmp_path, capsys):
    assert main(["render", str(tmp_path / "missing")]) == 2
    assert capsys.readouterr().err.startswith("cac-explain render:")
    run = write_run(tmp_path / "run")
    assert main(["render", str(run), "--camera", "nope", "--max-steps", "2"]) == 2
    assert "no camera 'nope'" in capsys.readouterr().err
