"""The dashboard API over a real short run, through a real `cac-explain serve` process."""

from __future__ import annotations

import json
import math

import pytest

from cac_explain import open_run

RUN_ID = "reach-cac"


def test_runs_lists_the_run_with_its_progress(server, trained_run):
    reply = server.get("/api/runs")
    assert reply.status == 200
    (summary,) = reply.json()
    run = open_run(trained_run)
    assert summary["id"] == RUN_ID and summary["task_id"] == "metaworld/reach-v3"
    assert summary["action_names"] == run.action_names
    assert (summary["intervals"], summary["evaluations"], summary["checkpoints"]) == (4, 2, 2)
    assert summary["last_step"] == 400 and summary["total_steps"] == 400
    assert summary["error"] is None


def test_run_detail_names_dimensions_and_progress_signals(server, trained_run):
    detail = server.get(f"/api/runs/{RUN_ID}").json()
    run = open_run(trained_run)
    assert detail["observation_names"] == run.observation_names
    assert detail["config"]["causal_interval"] == 100
    assert "grasp_success" in detail["reward_component_names"]
    assert detail["warnings"] == []


def test_timeline_has_one_series_per_action_matching_the_reader(server, trained_run):
    timeline = server.get(f"/api/runs/{RUN_ID}/timeline").json()
    frame = open_run(trained_run).timeline
    assert timeline["steps"] == [100, 200, 300, 400]
    assert timeline["step_unit"] == "environment steps"
    assert list(timeline["weights"]) == timeline["action_names"]
    for name, values in timeline["weights"].items():
        assert values == pytest.approx(frame[f"weights[{name}]"].tolist())


def test_metrics_are_column_oriented_evaluations(server, trained_run):
    metrics = server.get(f"/api/runs/{RUN_ID}/metrics").json()
    frame = open_run(trained_run).metrics
    assert metrics["steps"] == [200, 400]
    assert metrics["mean_return"] == pytest.approx(frame["mean_return"].tolist())
    assert all(0 <= value <= 1 for value in metrics["success_rate"])
    assert metrics["reward_components"]["grasp_success"] == pytest.approx(
        frame["reward_components[grasp_success]"].tolist()
    )
    # One 200-step training episode ends before each evaluation.
    assert metrics["training_episodes"] == [1, 1]
    assert all(value in (0.0, 1.0) for value in metrics["training_success"])


def test_each_evaluation_gets_the_training_episodes_since_the_one_before(tmp_path):
    from support.runs import RunBuilder

    from cac_explain.server.routers.metrics import eval_metrics
    from cac_explain.server.snapshot import Snapshot

    with RunBuilder(tmp_path / "run", task_id="metaworld/reach-v3") as run:
        for step, ended, success in [
            (500, 2, 0.5),
            (1000, 5, 1.0),
            (1500, 5, None),
            (2500, 9, 0.25),
        ]:
            run.train(
                step, episodes=ended, **({} if success is None else {"episode_success": success})
            )
        for step in (1000, 2000, 3000):
            run.evaluation(step, mean_return=1.0, success_rate=0.0)
    metrics = eval_metrics(Snapshot.of(open_run(tmp_path / "run"), version=0))
    # Up to 1000: 2 + 3 episodes, 1 + 3 successes; up to 2000: none; up to 3000: 4, 1 success.
    assert metrics.training_episodes == [5, 0, 4]
    assert metrics.training_success == [0.8, None, 0.25]


def test_timeline_and_intervals_carry_the_bootstrap_intervals(server, trained_run):
    timeline = server.get(f"/api/runs/{RUN_ID}/timeline").json()
    assert timeline["ci_level"] == 0.9
    frame = open_run(trained_run).timeline
    for name in timeline["action_names"]:
        lo, hi = timeline["weights_lo"][name], timeline["weights_hi"][name]
        assert lo == pytest.approx(frame[f"weights_lo[{name}]"].tolist())
        assert all(a <= b for a, b in zip(lo, hi, strict=True))
    view = server.get(f"/api/runs/{RUN_ID}/intervals/400?top=5").json()
    assert view["n_resamples"] == 40 and view["ci_level"] == 0.9
    assert all(w["weight_lo"] <= w["weight_hi"] for w in view["weights"])
    effects = view["top_effects"]
    assert 0 < len(effects) <= 5
    assert [abs(e["value"]) for e in effects] == sorted((abs(e["value"]) for e in effects),
                                                        reverse=True)  # fmt: skip
    assert all(e["lo"] <= e["hi"] for e in effects)
    assert {e["kind"] for e in effects} <= {"single", "level", "change", "group"}


def test_exploration_is_the_train_records_per_dimension(server, trained_run):
    exploration = server.get(f"/api/runs/{RUN_ID}/exploration").json()
    frame = open_run(trained_run).train_scalars
    assert exploration["steps"] == frame["step"].tolist() == [100, 200, 300, 400]
    assert exploration["algo"] == "cac" and exploration["weights_applied"] is True
    assert exploration["alpha"][0] is None  # no update before learning_starts
    assert exploration["alpha"][1:] == pytest.approx(frame["alpha"].iloc[1:].tolist())
    names = exploration["action_names"]
    for name in names:
        column = frame[f"entropy_per_dim[{name}]"]
        # Before the first update (learning_starts 100) nothing was recorded: null, not NaN.
        assert exploration["entropy_per_dim"][name][0] is None and math.isnan(column.iloc[0])
        assert exploration["entropy_per_dim"][name][1:] == pytest.approx(column.iloc[1:].tolist())
    # The per-dimension entropies add up to the entropy of the same record.
    last = [exploration["entropy_per_dim"][name][-1] for name in names]
    assert sum(last) == pytest.approx(exploration["entropy"][-1], rel=1e-5)


def test_checkpoints_and_stages(server):
    assert server.get(f"/api/runs/{RUN_ID}/checkpoints").json() == [{"step": 200}, {"step": 400}]
    stages = server.get(f"/api/runs/{RUN_ID}/stages").json()
    # A non-empty timeline always has at least one stage: they tile it from start to end.
    assert stages["source"] == "detected" and stages["reason"] is None
    assert stages["stages"][0]["start_step"] == 0 and stages["stages"][-1]["end_step"] == 400
    assert all(stage["sentence"] for stage in stages["stages"])


def test_interval_view_is_everything_a_slider_position_shows(server, trained_run):
    view = server.get(f"/api/runs/{RUN_ID}/intervals/300?top=5").json()
    run = open_run(trained_run)
    row = run.timeline.set_index("step").loc[300]
    assert view["step"] == 300 and view["index"] == 2
    assert [w["name"] for w in view["weights"]] == run.action_names
    assert [w["weight"] for w in view["weights"]] == pytest.approx(
        [row[f"weights[{name}]"] for name in run.action_names]
    )
    magnitudes = [abs(o["coefficient"]) for o in view["top_observations"]]
    assert len(magnitudes) <= 5 and magnitudes == sorted(magnitudes, reverse=True)
    largest = max(
        (abs(row[f"observation_coefficients[{name}]"]), name)
        for name in run.observation_names
        if not math.isnan(row[f"observation_coefficients[{name}]"])
    )
    assert view["top_observations"][0]["name"] == largest[1]
    assert view["evaluation"]["step"] == 200  # the latest at or before 300
    assert view["checkpoint_step"] == 200  # the latest at or before 300, never a later policy
    early = server.get(f"/api/runs/{RUN_ID}/intervals/100").json()
    # No checkpoint that early: none is shown (the first would be a policy from later on).
    assert early["checkpoint_step"] is None and early["first_checkpoint_step"] == 200
    assert server.get(f"/api/runs/{RUN_ID}/intervals/400").json()["checkpoint_step"] == 400


def test_large_responses_are_compressed_and_scripts_do_not_block(server):
    import gzip

    plain = server.get("/vendor/plotly.min.js")
    packed = server.get("/vendor/plotly.min.js", headers={"Accept-Encoding": "gzip"})
    assert packed.headers.get("content-encoding") == "gzip"
    assert len(packed.body) < len(plain.body) / 3
    assert gzip.decompress(packed.body) == plain.body
    page = server.get("/").body.decode()
    assert '<script defer src="/vendor/plotly.min.js">' in page


def test_the_page_draws_with_the_figures_palette(server):
    from cac_explain.export.style import OKABE_ITO

    reply = server.get("/static/palette.js")
    assert reply.status == 200 and reply.headers["content-type"].startswith("text/javascript")
    assert f"export const PALETTE = {json.dumps(list(OKABE_ITO))};" in reply.body.decode()


def test_cached_responses_carry_an_etag_and_answer_304(server):
    first = server.get(f"/api/runs/{RUN_ID}/timeline")
    etag = first.headers["etag"]
    again = server.get(f"/api/runs/{RUN_ID}/timeline", headers={"If-None-Match": etag})
    assert again.status == 304 and again.body == b""


@pytest.mark.parametrize(
    ("path", "status", "words"),
    [
        ("/api/runs/nope", 404, "no run 'nope'"),
        ("/api/runs/nope/timeline", 404, "no run 'nope'"),
        ("/api/runs/nope/posthoc", 404, "no run 'nope'"),
        (f"/api/runs/{RUN_ID}/intervals/150", 404, "the nearest is 100"),
        (f"/api/runs/{RUN_ID}/intervals/99999999", 404, "no causal interval"),
        (f"/api/runs/{RUN_ID}/intervals/-5", 422, "greater than or equal"),
        (f"/api/runs/{RUN_ID}/intervals/abc", 422, "integer"),
        (f"/api/runs/{RUN_ID}/intervals/100?top=0", 422, "greater than or equal"),
        (f"/api/runs/{RUN_ID}/intervals/100?top=1000", 422, "less than or equal"),
        ("/api/runs/..%2F..%2Fetc/timeline", 404, ""),
        ("/api/runs/.hidden/timeline", 422, "pattern"),
        ("/static/../run.json", 404, ""),
        ("/static/..%2F..%2Fpyproject.toml", 404, ""),
    ],
)
def test_bad_requests_get_a_4xx_with_a_message(server, path, status, words):
    reply = server.get(path)
    assert reply.status == status, reply.body
    assert words in reply.body.decode()


def test_no_endpoint_answers_5xx_for_odd_input(server):
    odd = ["0", "1", "100", "4000000000000000000000", "1e3", "%00", "null", "-0"]
    for run_id in (RUN_ID, "x", "a" * 300):
        for suffix in ("", "/timeline", "/metrics", "/checkpoints", "/stages"):
            assert server.get(f"/api/runs/{run_id}{suffix}").status < 500
        for step in odd:
            assert server.get(f"/api/runs/{run_id}/intervals/{step}").status < 500


def test_page_docs_and_plotly_are_served_locally(server):
    page = server.get("/")
    assert page.status == 200 and b'src="/vendor/plotly.min.js"' in page.body
    assert b"cdn" not in page.body.lower()
    plotly = server.get("/vendor/plotly.min.js")
    assert plotly.status == 200 and len(plotly.body) > 1_000_000
    assert server.get("/static/app.js").status == 200
    # The API's documentation page, offline too: every asset from this server.
    docs = server.get("/docs")
    assert docs.status == 200 and b"https://" not in docs.body
    for asset in ("/vendor/api-docs/swagger-ui-bundle.js", "/vendor/api-docs/swagger-ui.css"):
        assert asset.encode() in docs.body and server.get(asset).status == 200
    paths = server.get("/openapi.json").json()["paths"]
    assert "/api/runs/{run_id}/intervals/{step}" in paths and "/api/events" in paths


def test_posthoc_evaluations_are_served_per_checkpoint_as_they_are_written(
    growing_folder, start_server
):
    from cac_explain.explain.posthoc import plan_jobs, run_jobs

    server = start_server(growing_folder)
    (run_id,) = [run["id"] for run in server.get("/api/runs").json()]
    assert server.get(f"/api/runs/{run_id}/posthoc").json() == {"protocols": {}}
    run = open_run(growing_folder / "reach-cac")
    jobs, _ = plan_jobs([run], episodes=2, steps=[400])
    run_jobs(jobs)
    served = server.get(f"/api/runs/{run_id}/posthoc").json()["protocols"]
    episodes = open_run(growing_folder / "reach-cac").posthoc_evaluations
    assert set(served) == {"stochastic", "held-out"}
    for protocol, series in served.items():
        mine = episodes[episodes["protocol"] == protocol]
        assert series["steps"] == [400] and series["episodes"] == [2]
        assert series["successes"] == [int(mine["success"].astype(bool).sum())]
        assert series["mean_return"] == pytest.approx([mine["return"].mean()])
    assert server.get("/api/runs/nope/posthoc").status == 404
