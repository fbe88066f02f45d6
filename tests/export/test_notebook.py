"""The notebooks run top to bottom (nbclient): explore_run.ipynb exports the paper figure of a run,
hammer_study.ipynb reproduces the README's results from the shipped study."""

from pathlib import Path

import nbformat
import pytest
from export_sample_runs import write_sample_run
from nbclient import NotebookClient

NOTEBOOKS = Path(__file__).resolve().parents[2] / "notebooks"
NOTEBOOK = NOTEBOOKS / "explore_run.ipynb"
STUDY_NOTEBOOK = NOTEBOOKS / "hammer_study.ipynb"


def test_notebook_runs_and_exports(tmp_path, monkeypatch):
    run = write_sample_run(tmp_path / "run")
    out = tmp_path / "exports"
    monkeypatch.setenv("CAC_EXPLAIN_RUN", str(run))
    monkeypatch.setenv("CAC_EXPLAIN_EXPORT_DIR", str(out))
    notebook = nbformat.read(NOTEBOOK, as_version=4)
    client = NotebookClient(
        notebook, kernel_name="python3", timeout=120,
        resources={"metadata": {"path": str(NOTEBOOK.parent)}},
    )  # fmt: skip
    client.execute()
    outputs = [o for cell in notebook.cells if cell.cell_type == "code" for o in cell.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    assert any("image/png" in o.get("data", {}) for o in outputs)
    printed = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    assert "gripper effort" in printed and "3 stages" in printed
    assert {p.name for p in out.iterdir()} == {
        "causal-weights.pdf", "causal-weights.svg", "causal-weights.png", "timeline.csv",
    }  # fmt: skip


def test_the_study_notebook_reads_the_shipped_studys_results():
    notebook = nbformat.read(STUDY_NOTEBOOK, as_version=4)
    client = NotebookClient(
        notebook, kernel_name="python3", timeout=240,
        resources={"metadata": {"path": str(NOTEBOOKS)}},
    )  # fmt: skip
    client.execute()
    outputs = [o for cell in notebook.cells if cell.cell_type == "code" for o in cell.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    assert sum("image/png" in o.get("data", {}) for o in outputs) == 2  # CAC's and SAC's seeds
    printed = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    shown = "".join(o.get("data", {}).get("text/plain", "") for o in outputs)
    assert "cac [0, 1, 2]" in printed and "sac [0, 1, 2]" in printed
    assert printed.count("in 2 of 3 seeds") >= 2  # the README's group stages
    checks = [line for line in printed.splitlines() if "Spearman rho" in line]
    assert len(checks) == 2 and all("with the 3 seeds resampled" in line for line in checks)
    assert "0.267" in shown and "0.556" in shown  # the README's IQM and P(CAC > SAC)


@pytest.mark.parametrize("path", [NOTEBOOK, STUDY_NOTEBOOK], ids=lambda p: p.name)
def test_notebook_is_saved_valid_and_without_outputs(path):
    notebook = nbformat.read(path, as_version=4)
    nbformat.validate(notebook)
    assert all(not cell.outputs for cell in notebook.cells if cell.cell_type == "code")
