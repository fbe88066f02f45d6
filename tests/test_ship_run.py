"""scripts/ship_run.py: a real (tiny) trained run shipped as the repository ships runs: records,
fp16 policy-only checkpoints, stored checks, a README with the command, machine and wall time,
and nothing to resume from."""

import json
import subprocess
import sys
from pathlib import Path

from support.runs import tiny_pendulum_config

from cac_explain.runs import open_run
from cac_explain.runs.checkpoints import load_tensors
from cac_explain.training import Trainer

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "ship_run.py"


def test_a_shipped_run_reads_as_the_run_it_came_from_without_its_resume_state(tmp_path):
    config = tiny_pendulum_config("cac", 400, eval_every=200, checkpoint_every=100)
    source = tmp_path / "source"
    Trainer(config, source).run()
    (source / "checks").mkdir()
    (source / "checks" / "intervention-000000400-ep10-ns1-seed0.json").write_text("{}\n")
    dest = tmp_path / "shipped"
    command = "cac-explain train gym/Pendulum-v1 --algo cac --steps 400"
    reply = subprocess.run(
        [sys.executable, str(SCRIPT), str(source), str(dest), "--checkpoints", "3",
         "--command", command],
        capture_output=True, text=True,
    )  # fmt: skip
    assert reply.returncode == 0, reply.stderr
    summary = json.loads(reply.stdout.splitlines()[-1])
    assert summary["checkpoints"] == [100, 200, 400] and summary["last_step"] == 400

    shipped, original = open_run(dest, strict=True), open_run(source)
    assert shipped.records("timeline") == original.records("timeline")
    assert shipped.records("eval") == original.records("eval")
    tensors, metadata = load_tensors(dest / "checkpoints" / "policy-000000400.safetensors")
    assert metadata["dtype"] == "float16"
    assert all(str(t.dtype) == "torch.float16" for t in tensors.values() if t.is_floating_point())
    assert not any(path.name == "resume" for path in dest.rglob("*"))
    assert (dest / "checks" / "intervention-000000400-ep10-ns1-seed0.json").is_file()

    readme = (dest / "README.md").read_text()
    assert f"`{command}`" in readme
    machine = json.loads((source / "run.json").read_text())["machine"]
    assert machine["cpu"] in readme and "h of training" in readme
    precision = "bf16 autocast" if shipped.config["agent"]["bf16"] else "fp32"
    assert f"matmuls in {precision};" in readme
    assert "400 environment steps (of 400 planned)" in readme
    assert "3 policy-only checkpoints (float16 safetensors)" in readme
    assert "cannot be resumed" in readme

    # Evaluated where it is shipped, its README is written again with the post hoc results,
    # keeping its command and provenance.
    cli = "import sys; from cac_explain.cli import main; sys.exit(main(sys.argv[1:]))"
    reply = subprocess.run(
        [sys.executable, "-c", cli, "evaluate", str(dest), "--episodes", "1", "--steps", "400",
         "--workers", "1", "--no-progress"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert reply.returncode == 0, reply.stderr
    text = readme.replace("- Command:", "- Provenance: retrained from step 0\n- Command:", 1)
    (dest / "README.md").write_text(text)
    reply = subprocess.run([sys.executable, str(SCRIPT), "--refresh-readme", str(dest)],
                           capture_output=True, text=True)  # fmt: skip
    assert reply.returncode == 0, reply.stderr
    refreshed = (dest / "README.md").read_text()
    assert f"`{command}`" in refreshed and "- Provenance: retrained from step 0" in refreshed
    assert (
        "the stochastic policy on its own configuration: 1 checkpoints of 1 episodes, mean return"
        in refreshed
    )
