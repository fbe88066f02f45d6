"""ACE's causal_weight.csv as a run, and back again."""

import csv

import numpy as np
import pytest

from cac_explain import open_run
from cac_explain.cli import main
from cac_explain.explain import detect_stages
from cac_explain.export import export_ace_csv
from cac_explain.importers.ace import AceFormatError, import_ace_csv, read_ace_csv


def write_ace_csv(path, steps, weights, style="ace"):
    """As ACE's main.py writes it (``', '.join(map(str, w))``), or as str(ndarray) forks do."""
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=["Time Step", "Causal Weights"])
        writer.writeheader()
        for step, row in zip(steps, weights, strict=True):
            text = ", ".join(map(str, row)) if style == "ace" else str(np.asarray(row))
            csv.writer(handle).writerow([step, text])
    return path


@pytest.fixture
def ace_weights():
    rng = np.random.default_rng(3)
    logits = rng.normal(0, 1, (12, 4))
    weights = np.exp(logits) / np.exp(logits).sum(axis=1, keepdims=True) * 4
    return [10000 * (i + 1) for i in range(12)], weights.astype(np.float32)


def test_import_round_trips(tmp_path, ace_weights):
    steps, weights = ace_weights
    source = write_ace_csv(tmp_path / "causal_weight.csv", steps, weights)
    run = open_run(import_ace_csv(source, tmp_path / "run"))
    assert run.algo == "ace" and run.action_names == ["a0", "a1", "a2", "a3"]
    assert run.timeline["step"].tolist() == steps
    columns = [f"weights[a{i}]" for i in range(4)]
    as_written = np.array([[float(str(value)) for value in row] for row in weights])
    np.testing.assert_array_equal(run.timeline[columns].to_numpy(), as_written)
    assert run.causal_interval == 10000 and run.weights_applied
    assert run.provenance.startswith("imported from the ACE code's causal_weight.csv")
    with pytest.raises(ValueError, match="has no task to replay its policies in"):
        run.task_options()
    # ...and back: the same steps and the same numbers, in ACE's own layout.
    back = export_ace_csv(run, tmp_path / "back.csv")
    again_steps, again_weights = read_ace_csv(back)
    assert again_steps == steps
    np.testing.assert_array_equal(again_weights, as_written)
    assert back.read_text().splitlines()[0] == "Time Step,Causal Weights"
    assert detect_stages(run)  # an imported run is explained like any other


def test_bracketed_vectors_and_repeated_steps(tmp_path, ace_weights):
    steps, weights = ace_weights
    # ACE logs inside the update loop: with updates_per_step > 1 a step repeats; the last wins.
    repeated = [steps[0], *steps]
    rows = np.vstack([np.ones(4), weights])
    source = write_ace_csv(tmp_path / "forked.csv", repeated, rows, style="numpy")
    assert "[" in source.read_text()
    parsed_steps, parsed = read_ace_csv(source)
    assert parsed_steps == steps
    np.testing.assert_allclose(parsed, weights, rtol=1e-6)


def test_task_names_and_explicit_names(tmp_path, ace_weights):
    steps, weights = ace_weights
    source = write_ace_csv(tmp_path / "c.csv", steps, weights)
    hammer = open_run(import_ace_csv(source, tmp_path / "hammer", task_id="metaworld/hammer-v3"))
    assert hammer.action_names[-1] == "gripper effort" and hammer.task_id == "metaworld/hammer-v3"
    with pytest.raises(AceFormatError, match="4 weights per row but 2 action names"):
        import_ace_csv(source, tmp_path / "bad", action_names=["x", "y"])


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("step,weights\n1,2\n", "no Causal Weights, Time Step column"),
        ("Time Step,Causal Weights\n", "no causal-weight rows"),
        ('Time Step,Causal Weights\n100,"1.0, nan"\n', "no finite weight vector"),
        ('Time Step,Causal Weights\n100,"1.0, x"\n', ":2:"),
        ('Time Step,Causal Weights\n100,"1, 1"\n200,"1, 1, 1"\n', "3 weights, not as before"),
    ],
)
def test_malformed_files_name_the_problem(tmp_path, content, message):
    path = tmp_path / "causal_weight.csv"
    path.write_text(content)
    with pytest.raises(AceFormatError, match=message):
        read_ace_csv(path)


def test_import_ace_command(tmp_path, ace_weights, capsys):
    steps, weights = ace_weights
    source = write_ace_csv(tmp_path / "c.csv", steps, weights)
    assert main(["import-ace", str(source), str(tmp_path / "run"), "--action-names",
                 "dx, dy, dz, grip"]) == 0  # fmt: skip
    assert open_run(tmp_path / "run").action_names == ["dx", "dy", "dz", "grip"]
    assert main(["import-ace", str(tmp_path / "missing.csv"), str(tmp_path / "r2")]) == 2
    assert "cac-explain import-ace:" in capsys.readouterr().err
