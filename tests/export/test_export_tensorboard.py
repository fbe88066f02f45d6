"""A run's records as TensorBoard scalars: written while a real run trains (`--tensorboard`) and
exported from an existing one, read back with TensorBoard's own event reader."""

import subprocess
import sys

import numpy as np
import pytest
from support.runs import tiny_pendulum_config
from term_runs import fit_post_hoc, train_reacher

pytest.importorskip("tensorboard")
from tensorboard.backend.event_processing.event_accumulator import (
    EventAccumulator,
)

from cac_explain.export import export
from cac_explain.runs import open_run
from cac_explain.runs.posthoc import term_fit_records
from cac_explain.runs.tensorboard import STREAMS, posthoc_scalars, record_scalars
from cac_explain.training import Trainer
from cac_explain.training.hooks import TensorBoardHook, TrainingHook


def read_scalars(logdir) -> dict[str, dict[int, float]]:
    """tag -> step -> value, as TensorBoard shows them (a resumed session's START purges)."""
    events = EventAccumulator(str(logdir), size_guidance={"scalars": 0})
    events.Reload()
    return {
        tag: {event.step: event.value for event in events.Scalars(tag)}
        for tag in events.Tags()["scalars"]
    }


def expected_scalars(run) -> dict[str, dict[int, float]]:
    """The run's own records, as float32 (TensorBoard's simple_value)."""
    expected: dict[str, dict[int, float]] = {}
    for stream in STREAMS:
        for record in run.records(stream):
            for tag, value in record_scalars(stream, record, run.action_names):
                expected.setdefault(tag, {})[record["step"]] = float(np.float32(value))
    return expected


class CrashAt(TrainingHook):
    """Fails the session at the train record of `step`, before that step's checkpoint."""

    def __init__(self, step):
        self.step = step

    def on_train_record(self, trainer, record, progress):
        if record["step"] == self.step:
            raise RuntimeError("planted crash")


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A real CAC run trained with the TensorBoard hook, crashed at step 300 after its records
    there were written but before their resume state, then resumed (from 200) to 500: the
    second session rewrites steps 201-300."""
    folder = tmp_path_factory.mktemp("tb")
    run_dir, logdir = folder / "run", folder / "events"
    config = tiny_pendulum_config("cac", total_steps=500, checkpoint_every=200)
    with pytest.raises(RuntimeError, match="planted crash"):
        Trainer(config, run_dir, hooks=[TensorBoardHook(logdir), CrashAt(300)]).run()
    first_session = read_scalars(logdir)
    Trainer.resume(run_dir, hooks=[TensorBoardHook(logdir)]).run()
    return open_run(run_dir), logdir, first_session


def test_the_hook_writes_every_record_while_training(trained):
    run, logdir, first_session = trained
    assert max(first_session["train/steps_per_s"]) == 300
    written, expected = read_scalars(logdir), expected_scalars(run)
    assert written == expected
    names = run.action_names
    assert {f"causal_weight/{names[0]}", f"causal_weight_lo/{names[0]}",
            f"causal_weight_hi/{names[0]}", "train/critic_loss", "train/alpha",
            f"train/entropy_per_dim/{names[0]}", "eval/mean_return"} <= set(written)  # fmt: skip
    # One value per step, the second session's, although both wrote step 300: its START purged
    # what the first session wrote after 200.
    assert sorted(written["train/steps_per_s"]) == [r["step"] for r in run.records("train")]
    assert written["train/steps_per_s"][300] != first_session["train/steps_per_s"][300]
    assert max(written[f"causal_weight/{names[0]}"]) == 500


def test_the_export_of_an_existing_run_equals_its_records(trained, tmp_path):
    run = trained[0]
    out = export(run, "timeline", "tensorboard", tmp_path / "exported")
    assert out == tmp_path / "exported"
    assert read_scalars(out) == expected_scalars(run)


def test_record_scalars_skips_what_is_not_a_finite_number():
    names = ["a", "b"]
    record = {"step": 5, "weights": [1.2, None], "weights_lo": [1.0, float("nan")],
              "applied": True, "method": "directlingam",
              "observation_coefficients": [1, 2, 3]}  # fmt: skip
    assert record_scalars("timeline", record, names) == [
        ("causal_weight/a", 1.2), ("causal_weight_lo/a", 1.0), ("causal/applied", 1.0),
    ]  # fmt: skip
    evaluation = {"step": 5, "success_rate": None, "reward_components": {"grasp": 0.5}}
    assert record_scalars("eval", evaluation, names) == [("eval/reward_components/grasp", 0.5)]
    with pytest.raises(ValueError, match="stream must be one of"):
        record_scalars("nope", {}, names)


def test_record_scalars_names_each_terms_weights_coefficients_and_share():
    record = {"step": 5, "weights": [1.1, 0.9], "terms": {
        "dist": {"weights": [1.2, 0.8], "action_coefficients_lo": [0.1, None],
                 "variance_share": 0.7, "n_failed_resamples": 0, "fallback_reason": None},
        "ctrl": {"weights": None, "fallback_reason": "constant term"},
    }}  # fmt: skip
    assert record_scalars("timeline", record, ["a", "b"]) == [
        ("causal_weight/a", 1.1), ("causal_weight/b", 0.9),
        ("terms/dist/weight/a", 1.2), ("terms/dist/weight/b", 0.8),
        ("terms/dist/coefficient_lo/a", 0.1), ("terms/dist/variance_share", 0.7),
        ("terms/dist/n_failed_resamples", 0.0),
    ]  # fmt: skip
    assert posthoc_scalars(record, ["a", "b"])[2] == ("posthoc/terms/dist/weight/a", 1.2)


def test_the_term_weights_as_training_writes_them_and_as_the_export_adds_post_hoc(tmp_path):
    """A real Reacher-v5 run writes its terms' fits while it trains; its export writes the same
    events and, under posthoc/, the post hoc fit of its last checkpoint."""
    logdir = tmp_path / "events"
    run = open_run(train_reacher(tmp_path / "run", hooks=[TensorBoardHook(logdir)]))
    written = read_scalars(logdir)
    assert written == expected_scalars(run)
    name = run.action_names[0]
    frame = run.term_weights
    for term in ("dist", "ctrl"):
        rows = frame[(frame["term"] == term) & (frame["dimension"] == name)]
        assert written[f"terms/{term}/weight/{name}"] == dict(
            zip(rows["step"], np.float32(rows["weight"]).tolist(), strict=True)
        )
        assert set(written[f"terms/{term}/coefficient_hi/{name}"]) == {100, 200, 300}
        assert set(written[f"terms/{term}/variance_share"]) == {100, 200, 300}
    fit_post_hoc(run.path, (300,), samples=200)
    exported = read_scalars(export(run, "timeline", "tensorboard", tmp_path / "exported"))
    posthoc = {tag: values for tag, values in exported.items() if tag.startswith("posthoc/")}
    assert {tag: values for tag, values in exported.items() if tag not in posthoc} == written
    (stored,) = term_fit_records(run.path)
    fit = stored["fit"]["terms"]["dist"]
    assert posthoc[f"posthoc/terms/dist/weight/{name}"] == {
        300: float(np.float32(fit["weights"][0]))
    }
    assert set(posthoc[f"posthoc/causal_weight/{name}"]) == {300}


def test_the_cli_writes_a_folder_and_refuses_stdout(trained, tmp_path):
    run = trained[0]
    command = [sys.executable, "-m", "cac_explain", "export", str(run.path), "--format",
               "tensorboard"]  # fmt: skip
    done = subprocess.run([*command, "--out", str(tmp_path / "tb")], capture_output=True,
                          text=True, timeout=120, check=True)  # fmt: skip
    assert done.stdout.strip() == str(tmp_path / "tb")
    assert read_scalars(tmp_path / "tb") == expected_scalars(run)
    refused = subprocess.run([*command, "--out", "-"], capture_output=True, text=True,
                             timeout=120)  # fmt: skip
    assert refused.returncode == 2
    assert "writes a folder" in refused.stderr and refused.stdout == ""
