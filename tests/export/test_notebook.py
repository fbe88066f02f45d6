"""notebooks/explore_run.ipynb runs top to bottom (nbclient) and exports the paper figure."""

from pathlib import Path

import nbformat
from export_sample_runs import write_sample_run
from nbclient import NotebookClient

NOTEBOOK = Path(__file__).resolve().parents[2] / "notebooks" / "explore_run.ipynb"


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


def test_notebook_is_saved_valid_and_without_outputs():
    notebook = nbformat.read(NOTEBOOK, as_version=4)
    nbformat.validate(notebook)
    assert all(not cell.outputs for cell in notebook.cells if cell.cell_type == "code")
