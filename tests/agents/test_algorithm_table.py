"""The table of algorithms (`agents/algorithms.py`): a row added in one place is trainable by
`cac-explain train --algo` and served as a run trained here (docs/extending.md, "A new
algorithm")."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from support.server import CLI_MAIN, Server

from cac_explain.agents import ALGORITHMS, Algorithm, algorithm, register_algorithm

# An extension's algorithm: SAC at a fixed temperature, its own config class and one row.
TOY_ALGORITHM = """
from dataclasses import dataclass, field
from cac_explain.agents import Algorithm, register_algorithm
from cac_explain.agents.config import SACConfig

@dataclass(frozen=True)
class FixedTemperatureConfig(SACConfig):
    autotune_alpha: bool = field(default=False, metadata={"help": "learn alpha", "choices": None})
    initial_alpha: float = field(default=0.05, metadata={"help": "the alpha", "choices": None})

register_algorithm(Algorithm(
    name="sac-fixed-temperature",
    summary="SAC at a fixed temperature",
    config_class=FixedTemperatureConfig,
    agent_class="cac_explain.agents.sac:CausalSAC",
    agent_options={"causal": False},
    preset_family="sac",
    applies_weights=False,
    in_study=False,
))
"""


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", TOY_ALGORITHM + CLI_MAIN, *args],
                          capture_output=True, text=True, timeout=600)  # fmt: skip


def test_an_algorithm_added_to_the_table_trains_and_is_served_as_trained_here(tmp_path):
    helped = _cli("train", "--help")
    assert helped.returncode == 0, helped.stderr
    assert "{cac,sac,td3,sac-fixed-temperature}" in helped.stdout
    assert "sac-fixed-temperature: SAC at a fixed temperature" in " ".join(helped.stdout.split())

    run_dir = tmp_path / "toy"
    trained = _cli(
        "train", "gym/Pendulum-v1", "--algo", "sac-fixed-temperature", "--run", str(run_dir),
        "--preset", "fast", "--steps", "300", "--random-steps", "100", "--learning-starts",
        "100", "--causal-interval", "100", "--causal-samples", "100", "--eval-every", "300",
        "--eval-episodes", "1", "--checkpoint-every", "300", "--train-log-every", "100",
        "--hidden", "16,16", "--batch-size", "16", "--no-progress",
    )  # fmt: skip
    assert trained.returncode == 0, trained.stderr
    stored = json.loads((run_dir / "run.json").read_text())
    assert stored["algo"] == "sac-fixed-temperature"
    assert stored["config"]["agent"]["autotune_alpha"] is False
    # The row's config reached the agent: the temperature stayed at the toy's default.
    updates = [json.loads(line) for line in (run_dir / "train.jsonl").read_text().splitlines()]
    alphas = [record["alpha"] for record in updates if record.get("updates")]
    assert alphas and alphas == pytest.approx([0.05] * len(alphas))

    with Server(run_dir, setup=TOY_ALGORITHM) as server:
        (summary,) = server.get("/api/runs").json()
        assert summary["algo"] == "sac-fixed-temperature"
        assert summary["provenance"] is None and summary["total_steps"] == 300
        exploration = server.get(f"/api/runs/{summary['id']}/exploration").json()
        assert exploration["weights_applied"] is False
        served = [alpha for alpha in exploration["alpha"] if alpha is not None]
        assert served == pytest.approx(alphas)

    # Without the extension the same folder reads as an import of an unknown algorithm.
    plain = subprocess.run(
        [sys.executable, "-c", "from cac_explain import open_run; import sys; "
         "run = open_run(sys.argv[1]); print(run.trained_here, run.provenance)", str(run_dir)],
        capture_output=True, text=True, check=True,
    )  # fmt: skip
    assert plain.stdout.startswith("False ") and "not registered" in plain.stdout


def test_the_table_refuses_a_second_row_of_a_name_and_names_the_algorithms():
    with pytest.raises(ValueError, match="registered already"):
        register_algorithm(ALGORITHMS["cac"])
    with pytest.raises(ValueError, match=r"algo must be one of \('cac', 'sac', 'td3'"):
        algorithm("ppo")
    with pytest.raises(ValueError, match="module:Class"):
        register_algorithm(
            Algorithm("toy", "a toy", ALGORITHMS["td3"].config_class, "TD3", "td3", False, False)
        )


def test_the_built_in_rows_say_what_each_algorithm_is():
    cac, sac, td3 = (ALGORITHMS[name] for name in ("cac", "sac", "td3"))
    assert cac.applies_weights and not sac.applies_weights and not td3.applies_weights
    assert cac.in_study and not sac.in_study and not td3.in_study
    assert cac.config_class is sac.config_class is not td3.config_class
    assert (cac.preset_family, td3.preset_family) == ("sac", "td3")
