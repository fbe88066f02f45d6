"""GET /api/runs/{run}/terms through a real `cac-explain serve`: a gym/Reacher-v5 run whose causal
steps fit its additive terms, a copy of a shipped hammer run with post hoc fits of its
multiplied terms (made while it is served), a run whose task declares none."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from support.runs import shipped_copy, tiny_reacher_config

from cac_explain import open_run
from cac_explain.cli import main
from cac_explain.training import Trainer


def _term_weights(*args: str | Path) -> None:
    """`cac-explain term-weights` as a user runs it (1000 transitions per checkpoint: a few
    seconds each), in this process, which has imported its libraries already."""
    assert main(["term-weights", *map(str, args), "--samples", "1000", "--workers", "1"]) == 0


def _reader_columns(frame, source: str, term: str, column: str) -> dict[str, list[float]]:
    """The reader's `Run.term_weights` of one source and term, as the API's columns (the same
    floats: both read the records' JSON)."""
    rows = frame[(frame["source"] == source) & (frame["term"] == term)]
    table = rows.pivot(index="step", columns="dimension", values=column)
    return {name: table[name].tolist() for name in table.columns}


@pytest.fixture(scope="module")
def reacher_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("terms") / "reacher"
    Trainer(tiny_reacher_config(), path).run()
    return path


def test_a_runs_training_fits_are_served_per_causal_step_as_the_reader_reads_them(
    reacher_run, start_server
):
    server = start_server(reacher_run)
    reply = server.get("/api/runs/reacher/terms")
    assert reply.status == 200
    terms = reply.json()
    run = open_run(reacher_run)
    assert terms["declared"] == run.reward_terms and terms["declared"]["additive"] is True
    assert terms["reason"] is None and terms["action_names"] == run.action_names
    training = terms["training"]
    assert training["steps"] == [100, 200, 300]
    # What each fit rests on: D_c's N_c transitions, and B resamples of them at level 0.9.
    assert training["n_samples"] == [100] * 3 and training["n_resamples"] == [5] * 3
    assert training["ci_level"] == [0.9] * 3 and training["method"] == ["directlingam"] * 3
    assert list(training["terms"]) == ["dist", "ctrl"]
    frame = run.term_weights
    fields = {"weights": "weight", "weights_lo": "weight_lo", "weights_hi": "weight_hi",
              "coefficients": "coefficient", "coefficients_lo": "coefficient_lo",
              "coefficients_hi": "coefficient_hi"}  # fmt: skip
    for term, fit in training["terms"].items():
        for field, column in fields.items():
            expected = _reader_columns(frame, "training", term, column)
            assert fit[field] == expected, (term, field)
        shares = frame[frame["term"] == term].groupby("step")["variance_share"].first()
        assert fit["variance_share"] == shares.tolist()
        bounds = zip(fit["variance_share_lo"], fit["variance_share_hi"], strict=True)
        assert all(lo <= hi for lo, hi in bounds)
        assert fit["fallback_reasons"] == [None] * 3 and fit["n_failed_resamples"] == [0] * 3
    # The total beside the terms is the timeline's own fit of the same D_c.
    timeline = server.get("/api/runs/reacher/timeline").json()
    assert training["total"]["weights"] == timeline["weights"]
    assert training["total"]["weights_lo"] == timeline["weights_lo"]
    assert terms["post_hoc"]["steps"] == [] and set(terms["post_hoc"]["terms"]) == {"dist", "ctrl"}


def test_post_hoc_fits_of_multiplied_terms_are_served_as_they_are_made(tmp_path, start_server):
    copy = shipped_copy("cac", 2, tmp_path / "hammer-v3-cac-s2", term_fits=False)
    _term_weights(copy, "--steps", "475000")
    server = start_server(copy)
    first = server.get("/api/runs/hammer-v3-cac-s2/terms").json()
    assert first["post_hoc"]["steps"] == [475000]
    # A fit made while the run is served, which the run's version does not count, is there at
    # the next request.
    _term_weights(copy, "--steps", "500000")
    terms = server.get("/api/runs/hammer-v3-cac-s2/terms").json()
    declared = terms["declared"]
    # The shipped run recorded no declaration: it is the one its post hoc fits used.
    assert declared["names"] == ["grasp_reward", "in_place_reward", "reward_quat"]
    assert declared["additive"] is False and "x reward_quat" in declared["combination"]
    assert terms["reason"] is None and terms["training"]["steps"] == []
    post_hoc = terms["post_hoc"]
    assert post_hoc["steps"] == [475000, 500000]
    assert post_hoc["n_samples"] == [1000, 1000] and post_hoc["n_resamples"] == [40, 40]
    assert list(post_hoc["terms"]) == declared["names"]
    frame = open_run(copy).term_weights
    for term, fit in post_hoc["terms"].items():
        assert fit["weights"] == _reader_columns(frame, "post hoc", term, "weight")
        assert fit["coefficients_hi"] == _reader_columns(frame, "post hoc", term, "coefficient_hi")
    # The total of each checkpoint's own rollouts, not the training timeline's at that step.
    stored = json.loads((copy / "posthoc" / "terms-000500000.json").read_text())["fit"]
    total = post_hoc["total"]["weights"]
    assert [total[name][1] for name in terms["action_names"]] == stored["weights"]


def test_a_hand_edited_fit_is_served_with_nulls_where_its_fields_are_not_numbers(
    tmp_path, start_server
):
    copy = shipped_copy("cac", 2, tmp_path / "hammer", term_fits=False)
    _term_weights(copy, "--steps", "500000")
    path = copy / "posthoc" / "terms-000500000.json"
    stored = json.loads(path.read_text())
    grasp = stored["fit"]["terms"]["grasp_reward"]
    grasp.update(weights="high", variance_share="0.7", n_failed_resamples="0")
    stored["fit"]["n_samples"] = 1000.5
    stored["fit"]["terms"]["reward_quat"] = [1, 2]  # not a fit at all
    path.write_text(json.dumps(stored))
    reply = start_server(copy).get("/api/runs/hammer/terms")
    assert reply.status == 200
    post_hoc = reply.json()["post_hoc"]
    assert post_hoc["n_samples"] == [None]
    fit = post_hoc["terms"]["grasp_reward"]
    assert all(values == [None] for values in fit["weights"].values())
    assert fit["variance_share"] == [None] and fit["n_failed_resamples"] == [None]
    assert all(values[0] is not None for values in fit["coefficients"].values())
    # A declared term with no fit at the step is said to be missing there.
    assert post_hoc["terms"]["reward_quat"]["fallback_reasons"] == [
        "no fit of this term recorded at this step"
    ]


def test_a_run_without_terms_says_why_in_one_line(server):
    terms = server.get("/api/runs/reach-cac/terms").json()
    # reach-v3 declares no terms (hammer-v3 is the Meta-World task that does): said as such.
    assert terms["declared"] is None
    assert terms["reason"] == (
        "No reward terms: metaworld/reach-v3 declares none (docs/causal.md names the tasks that "
        "do)."
    )
    assert terms["training"]["steps"] == [] and terms["post_hoc"]["steps"] == []
    assert terms["training"]["terms"] == {}


def test_a_run_recorded_before_terms_on_a_task_that_declares_them_says_how_to_fit_them(
    tmp_path, start_server
):
    copy = shipped_copy("cac", 0, tmp_path / "hammer", term_fits=False)
    terms = start_server(copy).get("/api/runs/hammer/terms").json()
    assert terms["declared"] is None  # its run.json predates the declaration
    assert terms["reason"] == (
        "No reward-term fits yet: metaworld/hammer-v3 declares grasp_reward, in_place_reward, "
        "reward_quat, but the run's causal steps recorded no fit of them and it has no post hoc "
        "fit; `cac-explain term-weights RUN` makes them at its checkpoints."
    )


def test_a_run_before_its_first_causal_step_names_its_declared_terms(tmp_path, start_server):
    Trainer(tiny_reacher_config(total_steps=100, causal_interval=200), tmp_path / "young").run()
    terms = start_server(tmp_path / "young").get("/api/runs/young/terms").json()
    assert terms["declared"]["names"] == ["dist", "ctrl"]
    assert terms["reason"].startswith("No reward-term fits yet: gym/Reacher-v5 declares dist, ctrl")


def test_an_unknown_run_is_a_404_naming_the_served_runs(server):
    reply = server.get("/api/runs/nope/terms")
    assert reply.status == 404 and reply.detail == "no run 'nope' on this server (runs: reach-cac)"
