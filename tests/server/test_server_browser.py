"""The page in headless Debian Chromium (Playwright): traces, slider, panels, a screenshot."""

from __future__ import annotations

import re
import tempfile
from pathlib import Path

import pytest

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    # This machine's network is closed: without these Chromium retries connections at start.
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
SCREENSHOT = Path(tempfile.gettempdir()) / "cac-explain-dashboard.png"

pytestmark = pytest.mark.skipif(
    not CHROMIUM.exists(), reason="Debian's chromium is not installed (apt-get install chromium)"
)


@pytest.fixture()
def page(tmp_path):
    sync_api = pytest.importorskip("playwright.sync_api", reason="pip install playwright")
    with sync_api.sync_playwright() as playwright:
        browser = playwright.chromium.launch_persistent_context(
            str(tmp_path / "profile"),
            executable_path=str(CHROMIUM),
            args=CHROMIUM_ARGS,
            headless=True,
            viewport={"width": 1400, "height": 1250},
        )
        try:
            yield browser.new_page()
        finally:
            browser.close()


def _weights(page) -> list[float]:
    return page.evaluate("() => document.getElementById('weights-plot').data[0].y.map(Number)")


# A loaded frame of checkpoint `checkpoint` (of run `run`, where it is not null) on the scene card;
# between checkpoints the card holds a progress bar and no frame at all.
FRAME_LOADED = """([checkpoint, run]) => {
    const image = document.getElementById('scene-frame');
    const path = `${run === null ? '' : `/runs/${run}`}/scenes/${checkpoint}/frames/`;
    return image && image.complete && image.naturalWidth > 0 && image.src.includes(path);
}"""


# Fetches every link matching a selector, one at a time; [href, status, bytes] for each.
DOWNLOAD_ALL = """async (selector) => {
  const results = [];
  for (const link of document.querySelectorAll(selector)) {
    const reply = await fetch(link.href);
    results.push([link.getAttribute('href'), reply.status, (await reply.arrayBuffer()).byteLength]);
  }
  return results;
}"""


def _only_this_machine(page) -> list[str]:
    """Blocks every request of the page and its frames that leaves 127.0.0.1, as a machine
    without a network would; the URLs it blocked."""
    from urllib.parse import urlsplit

    blocked: list[str] = []

    def route(route) -> None:
        url = route.request.url
        if url.startswith(("data:", "blob:")) or urlsplit(url).hostname == "127.0.0.1":
            route.continue_()
        else:
            blocked.append(url)
            route.abort()

    page.context.route("**/*", route)
    return blocked


# Pairs of a plot's texts (axis titles, tick labels, annotations such as the stage labels,
# legend entries) that overlap, and texts cut by their plot's edge, in every plot on screen.
TEXT_COLLISIONS = """() => {
  const texts = ['.xtitle', '.ytitle', '.y2title', '.x2title', '.y3title', '.xtick text',
    '.ytick text', '.y2tick text', '.x2tick text', '.y3tick text', '.annotation-text',
    '.legendtext', '.gtitle'].join(',');
  const found = [];
  for (const plot of document.querySelectorAll('.js-plotly-plot')) {
    if (!plot.offsetParent) continue;
    const edge = plot.getBoundingClientRect();
    const boxes = [...plot.querySelectorAll(texts)]
      .filter((el) => el.textContent.trim())
      .map((el) => [el.textContent.trim(), el.getBoundingClientRect()])
      .filter(([, r]) => r.width > 0 && r.height > 0);
    for (const [text, r] of boxes) {
      const cut = r.left < edge.left - 1 || r.right > edge.right + 1
        || r.top < edge.top - 1 || r.bottom > edge.bottom + 1;
      if (cut) found.push(`${plot.id}: "${text}" cut`);
    }
    boxes.forEach(([a, ra], i) => boxes.slice(i + 1).forEach(([b, rb]) => {
      const w = Math.min(ra.right, rb.right) - Math.max(ra.left, rb.left);
      const h = Math.min(ra.bottom, rb.bottom) - Math.max(ra.top, rb.top);
      if (w > 1 && h > 1) found.push(`${plot.id}: "${a}" on "${b}"`);
    }));
  }
  return found;
}"""


def _inside_window(page, selector: str) -> bool:
    box = page.locator(selector).bounding_box()
    size = page.viewport_size
    return (
        box is not None
        and 0 <= box["y"]
        and box["y"] + box["height"] <= size["height"]
        and 0 <= box["x"]
        and box["x"] + box["width"] <= size["width"]
    )


def _problems(page) -> list[str]:
    """What a page gets wrong from here on: uncaught errors, console errors, failed requests and
    answers of 400 or more."""
    problems: list[str] = []
    page.on("pageerror", lambda error: problems.append(str(error)))
    page.on("console", lambda m: problems.append(m.text) if m.type == "error" else None)
    page.on("requestfailed", lambda request: problems.append(f"failed {request.url}"))
    page.on(
        "response", lambda r: problems.append(f"{r.status} {r.url}") if r.status >= 400 else None
    )
    return problems


def _wait_for_frame(
    page, checkpoint: int, run: str | None = None, timeout: float = 180_000
) -> None:
    """Until the scene shows a loaded frame of `checkpoint` (of `run`, where given); past
    `timeout` (ms), fails with what the scene panel said instead, so that a timeout on another
    machine says why."""
    from playwright.sync_api import TimeoutError as PlaywrightTimeout

    try:
        page.wait_for_function(FRAME_LOADED, arg=[checkpoint, run], timeout=timeout)
    except PlaywrightTimeout:
        panel = page.evaluate(
            "() => ['scene-title', 'scene-body', 'scene-status']"
            ".map(id => `${id}: ${document.getElementById(id)?.innerText ?? '(none)'}`)"
        )
        raise AssertionError(f"no frame of checkpoint {checkpoint}: {panel}") from None


def _position_is(page, step: int) -> None:
    page.wait_for_function(
        f"() => document.getElementById('position').innerText.startsWith('step {step:,} ')"
    )


# Where the slider card and its track are on screen, and their sizes, in whole pixels.
SLIDER_BOXES = """() => ['slider-card', 'slider'].map((id) => {
    const box = document.getElementById(id).getBoundingClientRect();
    return [box.x, box.y, box.width, box.height].map(Math.round).join(' ');
  }).join(' | ')"""


# The drawn plots whose mode bar could upload the run's data to Plotly's cloud (plotly.js 4
# shows "Share chart..." unless told not to), by their element ids.
NO_CLOUD_ACTIONS = """() => [...document.querySelectorAll('.js-plotly-plot')].filter((plot) =>
    plot._context.showSendToCloud !== false || plot.querySelector(
      '.modebar-btn[data-title*="Share"], .modebar-btn[data-title*="Chart Studio"]')
  ).map((plot) => plot.id)"""


def test_dashboard_shows_the_run_and_the_slider_moves_every_panel(page, server, trained_run):
    """The walk, on a machine without a network (every request off 127.0.0.1 blocked), at
    1400x900: the scene beside the weights and the slider on the first screen, the 3D view
    through the dashboard's own port, the API docs from installed files."""
    from cac_explain import open_run

    blocked = _only_this_machine(page)
    sockets: dict[str, int] = {}  # websocket URL -> frames received
    closed: list[str] = []

    def count_frames(socket) -> None:
        sockets.setdefault(socket.url, 0)
        socket.on(
            "framereceived", lambda _: sockets.__setitem__(socket.url, sockets[socket.url] + 1)
        )
        socket.on("close", lambda _: closed.append(socket.url))

    page.on("websocket", count_frames)
    page.set_viewport_size({"width": 1400, "height": 900})
    errors: list[str] = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    page.goto(server.url + "/")
    page.wait_for_selector("body[data-ready=true]", state="attached", timeout=30_000)

    names = page.evaluate(
        "() => document.getElementById('timeline-plot').data"
        ".filter(t => t.legendgroup === 'weights').map(t => t.name)"
    )
    assert names == open_run(trained_run).action_names
    assert page.evaluate(NO_CLOUD_ACTIONS) == [], "a plot offers plotly's cloud upload"
    # Success twice over: the evaluations', and the training episodes' since each evaluation.
    successes = page.evaluate(
        "() => document.getElementById('timeline-plot').data"
        ".filter(t => t.legendgroup === 'eval' && t.yaxis === 'y2')"
        ".map(t => [t.name, t.customdata])"
    )
    assert successes == [
        ["evaluation success (deterministic)", None],
        ["training-episode success", [1, 1]],
    ]
    # Per-dimension exploration under the timeline, one entropy line per action, and the note
    # that this CAC run applies its weights.
    entropy_names = page.evaluate(
        "() => document.getElementById('exploration-plot').data"
        ".filter(t => t.legendgroup === 'entropy').map(t => t.name)"
    )
    assert entropy_names == [f"{name} entropy" for name in names]
    assert "scale each dimension" in page.locator("#exploration-note").inner_text()
    assert page.locator("#exploration-empty").is_hidden()
    assert page.locator("#timeline-note").inner_text() == ""  # it recorded intervals
    # Scrolled down to the scene, the slider is still on screen: the user scrubs and watches.
    page.locator("#scene-card").scroll_into_view_if_needed()
    slider = page.locator("#slider").bounding_box()
    assert 0 <= slider["y"] and slider["y"] + slider["height"] <= page.viewport_size["height"]
    page.evaluate("() => window.scrollTo(0, 0)")
    # Each weight's bootstrap interval is a band behind its line (two traces per dimension).
    bands = page.evaluate(
        "() => document.getElementById('timeline-plot').data"
        ".filter(t => t.legendgroup === 'bands').length"
    )
    assert bands == 2 * len(names)
    _position_is(page, 400)
    last_weights = _weights(page)
    # Not rendered yet: a background job renders it while the page stays usable. Once there, the
    # frame and the slider are both on the first screen, unscrolled.
    _wait_for_frame(page, 400)
    assert page.evaluate("() => window.scrollY") == 0
    assert _inside_window(page, "#scene-frame") and _inside_window(page, "#slider")
    # Export menu (every item a download link) and the rendered rollout's own downloads.
    page.wait_for_function(
        "() => document.querySelectorAll('#export-menu a[download]').length >= 13"
        " && document.querySelector(\"#scene-exports a[href$='rollout.mp4?step=400']\")"
    )

    # Headless Chromium draws WebGL in software: the 3D view starts off and says why; turned
    # on, its one Viser client stays (the same element and address) across checkpoints.
    assert not page.locator("#show-3d").is_checked()
    assert "software" in page.locator("#scene-3d-note").inner_text()
    page.locator("#show-3d").check()
    page.wait_for_function("() => document.getElementById('viser-frame').dataset.src")
    viser_src = page.evaluate(
        "() => { const f = document.getElementById('viser-frame'); f.dataset.mark = 'kept';"
        " return f.dataset.src; }"
    )
    assert viser_src == "/viser/"  # on the dashboard's own port: one forwarded port is enough

    page.locator("#slider").focus()
    page.keyboard.press("Home")
    _position_is(page, 100)
    assert _weights(page) != last_weights
    # Error bars on the interval's weights; standardized effects with theirs beside them.
    assert page.evaluate("() => document.getElementById('weights-plot').data[0].error_y.visible")
    effects = page.evaluate("() => document.getElementById('observations-plot').data[0]")
    assert effects["error_x"]["visible"] and effects["y"]
    cursor = page.evaluate("() => document.getElementById('timeline-plot').layout.shapes.at(-1)")
    assert cursor["x0"] == 100
    cursor = page.evaluate("() => document.getElementById('exploration-plot').layout.shapes.at(-1)")
    assert cursor["x0"] == 100
    assert page.locator("#observations-plot .bars path").count() > 0
    # Step 100 comes before the first checkpoint: the scene shows no later policy.
    page.wait_for_function(
        "() => document.getElementById('scene-body').innerText === 'No policy checkpoint this "
        "early in training: the first is at step 200.'"
    )

    page.keyboard.press("ArrowRight")
    _position_is(page, 200)
    _wait_for_frame(page, 200)
    page.locator("#scene-body input[type=range]").fill("120")
    page.wait_for_function("() => document.getElementById('scene-frame').src.endsWith('/120')")
    page.wait_for_function(FRAME_LOADED, arg=[200, None])
    kept = page.evaluate(
        "() => { const f = document.getElementById('viser-frame');"
        " return [f.dataset.mark, f.dataset.src, document.getElementById('viser-box').hidden]; }"
    )
    assert kept == ["kept", viser_src, False]
    page.wait_for_timeout(1500)  # let the Viser iframe draw before the picture
    # Viser's own "Software WebGL rendering detected" notice is dismissed: the page says it.
    viser = page.frame_locator("#viser-frame")
    assert viser.locator("canvas").count() > 0
    assert viser.get_by_text("Software WebGL rendering detected").count() == 0
    # Laid out as on a desktop (no phone layout whose control panel covers the scene), scaled.
    (client,) = [frame for frame in page.frames if "/viser/" in frame.url]
    assert client.evaluate("() => window.innerWidth") == 640
    # Its websocket too goes through the main port, and carries the scene.
    assert set(sockets) == {server.url.replace("http://", "ws://") + "/viser"}, sockets
    assert min(sockets.values()) > 0, sockets
    page.screenshot(path=str(SCREENSHOT), full_page=True)
    # Turned off, the 3D view lets its connection go: nothing draws a scene no one sees.
    assert not closed, closed
    page.locator("#show-3d").uncheck()
    page.wait_for_function("() => document.getElementById('viser-box').hidden")
    page.wait_for_timeout(500)
    assert closed == list(sockets), (closed, sockets)
    page.locator("#show-3d").check()
    page.wait_for_function(
        "() => document.getElementById('viser-frame').src.endsWith('/viser/')"
        " && !document.getElementById('viser-box').hidden"
    )

    page.goto(server.url + "/docs")
    page.wait_for_selector(".opblock", timeout=30_000)
    assert page.locator(".opblock").count() >= 20  # every operation, drawn offline
    assert not blocked, blocked
    assert not errors, errors


def test_the_compare_card_draws_curves_aggregates_time_and_sweeps(page, start_server, tmp_path,
                                                                   trained_run):  # fmt: skip
    import shutil

    from support.runs import shipped_run

    from cac_explain.runs.sweep_manifest import write_sweep

    for algo in ("cac", "sac"):
        shutil.copytree(shipped_run(algo), tmp_path / "served" / f"hammer-v3-{algo}-s0")
    shutil.copytree(trained_run, tmp_path / "served" / "sweep" / "reach-cac-s0")
    trial = {"trial_id": "reach-cac-s0", "task_id": "metaworld/reach-v3", "algo": "cac",
             "seed": 0, "overrides": {}, "total_steps": 400, "run_dir": "reach-cac-s0"}  # fmt: skip
    write_sweep(tmp_path / "served" / "sweep", name="tiny", grid={}, trials=[trial])
    server = start_server(tmp_path / "served")
    errors: list[str] = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    page.on("console", lambda m: errors.append(m.text) if m.type in ("error", "warning") else None)
    page.set_viewport_size({"width": 1400, "height": 900})
    page.goto(server.url + "/")
    page.wait_for_selector("#compare-card[data-ready=true]", state="attached", timeout=60_000)
    status = page.locator("#compare-status").inner_text()
    assert status.startswith("3 runs · 2 tasks · 2 variants"), status
    # The shown shipped run's post hoc evaluations are on its timeline from the first drawing.
    posthoc = page.evaluate(
        "() => document.getElementById('timeline-plot').data"
        ".filter(t => (t.name || '').startsWith('post hoc')).length"
    )
    assert posthoc == 2
    curve_names = page.evaluate(
        "() => document.getElementById('compare-curves').data.filter(t => t.name).map(t => t.name)"
    )
    assert sorted(set(curve_names)) == [
        "cac (n=1, band: seeds' range)",
        "sac (n=1, band: seeds' range)",
    ]
    # Per task, evaluation success, training-episode success and return, each on its own axis.
    titles = page.evaluate(
        "() => { const layout = document.getElementById('compare-curves').layout;"
        " return Object.keys(layout).filter(k => k.startsWith('yaxis')).sort()"
        ".map(k => layout[k].title.text); }"
    )
    assert titles == ["success rate", "training-episode success", "return"]
    aggregates = page.evaluate(
        "() => document.getElementById('compare-aggregates').data"
        ".map(t => [t.xaxis, t.marker.color, t.error_x.color])"
    )
    assert len({axis for axis, _, _ in aggregates}) == 4  # Median, IQM, Mean, Optimality Gap
    # Each error bar in its variant's colour (an array of colours is invalid: they came out black).
    assert all(marker == bar and bar.startswith("#") for _, marker, bar in aggregates)
    # What the seeds can say, in words: the interval's name, P(X > Y) with its interval, power.
    assert "seeds' range" in page.locator("#compare-intervals").inner_text()
    said = page.locator("#compare-seed-stats li").all_inner_texts()
    assert said[0].startswith("P(cac > sac) = ") and "under-covers" in said[0]
    assert "no spread to estimate power from" in said[1]  # one seed each
    bars = page.evaluate("() => document.getElementById('compare-time').data.map(t => t.name)")
    assert bars == ["cac", "sac"]
    # On the study's numbers too, no label runs into another or off its plot (the aggregates'
    # ticks once rotated and were cut at the bottom).
    page.wait_for_timeout(500)
    assert page.evaluate(TEXT_COLLISIONS) == []
    assert page.locator("#compare-files a[download]").count() >= 20
    grouped = page.evaluate(
        "() => [...document.querySelectorAll('#run-picker optgroup')]"
        ".map(g => [g.label, [...g.querySelectorAll('option')].map(o => o.value)])"
    )
    assert grouped == [["sweep tiny", ["reach-cac-s0"]]]
    page.locator("#sweeps summary").click()
    page.locator("#sweeps a", has_text="reach-cac-s0").click()
    page.wait_for_function("() => document.getElementById('run-picker').value === 'reach-cac-s0'")
    assert not errors, errors


def test_the_interventional_check_runs_from_the_page(page, server):
    errors: list[str] = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    page.goto(server.url + "/#run=reach-cac&step=400")
    page.wait_for_selector("body[data-ready=true]", state="attached", timeout=30_000)
    page.wait_for_function(
        "() => document.getElementById('intervention-title').innerText === 'checkpoint 400'"
    )
    page.select_option("#intervention-episodes", "3")
    page.wait_for_function(
        "() => document.getElementById('intervention-status').innerText.startsWith('not checked')"
    )
    page.locator("#intervention-run").click()
    page.wait_for_function(
        "() => document.getElementById('intervention-status').innerText.includes('Spearman')",
        timeout=240_000,
    )
    # Weights and effects in two panels over the same dimensions, each on its own axis.
    traces = page.evaluate(
        "() => document.getElementById('intervention-plot').data"
        ".map(t => [t.x.length, t.xaxis ?? 'x', t.yaxis ?? 'y'])"
    )
    assert traces == [[4, "x", "y"], [4, "x2", "y2"]]
    domains = page.evaluate(
        "() => { const l = document.getElementById('intervention-plot')._fullLayout;"
        " return [l.yaxis.domain, l.yaxis2.domain, l.xaxis.matches]; }"
    )
    (low, _), (_, high2), matches = domains
    assert high2 < low and matches == "x2"  # effects below weights, the dimensions aligned
    assert page.evaluate(TEXT_COLLISIONS) == []
    assert "3 episodes" in page.locator("#intervention-status").inner_text()
    assert not errors, errors


def test_the_address_is_followed_and_what_the_page_chose_is_said(page, server):
    """A newcomer edits the URL: a step between intervals goes to the nearest and says so; a
    step that is no step or an unknown run says what it showed instead; no console errors, no
    failed requests."""
    problems = _problems(page)
    page.goto(server.url + "/#run=reach-cac&step=200")
    page.wait_for_selector("body[data-ready=true]", state="attached", timeout=30_000)
    _position_is(page, 200)
    notice = page.locator("#notice")
    assert notice.is_hidden()

    page.evaluate("() => { location.hash = 'run=reach-cac&step=340'; }")
    _position_is(page, 300)
    assert "No causal interval at step 340; showing the nearest, step 300" in notice.inner_text()
    page.evaluate("() => { location.hash = 'run=reach-cac&step=abc'; }")
    _position_is(page, 400)
    assert '"abc" in the address is not a step' in notice.inner_text()
    page.evaluate("() => { location.hash = 'run=nope&step=100'; }")
    page.wait_for_function("() => document.getElementById('notice').innerText.includes('nope')")
    assert 'No run "nope" on this server' in notice.inner_text()

    # Space on a focused checkbox toggles it and does not start playback; Escape closes the menu.
    page.locator("#show-signals").focus()
    page.keyboard.press("Space")
    assert page.locator("#show-signals").is_checked()
    assert page.locator("#play").get_attribute("aria-label") == "play"  # not started
    # The arrows still move the slider from a focused checkbox, and the notice about the
    # address goes once the user moves on.
    before = page.locator("#slider").input_value()
    page.keyboard.press("ArrowRight")  # from step 100, the first interval
    page.wait_for_function(f"() => document.getElementById('slider').value !== '{before}'")
    assert notice.is_hidden()
    page.locator("#export-menu summary").click()
    assert page.evaluate("() => document.getElementById('export-menu').open")
    page.keyboard.press("Escape")
    assert not page.evaluate("() => document.getElementById('export-menu').open")
    assert not problems, problems


def test_the_scene_asks_again_after_a_lost_answer_but_not_after_a_refusal(page, server):
    """The answer about a checkpoint's scene is lost twice (a dropped connection, a restarting
    server): the panel says so, asks again and shows the frame. An answer of 409 is about the
    request itself: the panel shows its message and does not ask again."""
    import json

    asked = {200: 0, 400: 0}

    def lose_two(route) -> None:
        asked[200] += 1
        if asked[200] <= 2:
            route.abort("connectionreset")
        else:
            route.continue_()

    def refuse(route) -> None:
        asked[400] += 1
        route.fulfill(status=409, body=json.dumps({"detail": "no scene here"}))

    page.route(re.compile(r"/api/runs/reach-cac/scenes/200$"), lose_two)
    page.goto(server.url + "/#run=reach-cac&step=200")
    page.wait_for_selector("body[data-ready=true]", state="attached", timeout=30_000)
    page.wait_for_function(
        "() => document.getElementById('scene-body').innerText.includes('(asking again)')"
    )
    _wait_for_frame(page, 200)
    assert asked[200] >= 3

    page.route(re.compile(r"/api/runs/reach-cac/scenes/400$"), refuse)
    page.locator("#slider").focus()
    page.keyboard.press("End")
    page.wait_for_function(
        "() => document.getElementById('scene-body').innerText"
        " === 'Scene unavailable: no scene here'"
    )
    page.wait_for_timeout(4000)  # past the retry delay
    assert asked[400] == 1


@pytest.mark.parametrize("width", [480, 800, 1400])
def test_the_page_fits_the_screen_without_overlapping_labels(page, server, width):
    page.set_viewport_size({"width": width, "height": 900})
    page.goto(server.url + "/")
    page.wait_for_selector("body[data-ready=true]", state="attached", timeout=30_000)
    page.wait_for_function("() => document.getElementById('compare-card').dataset.ready")
    page.wait_for_timeout(500)  # plotly's resize after the last card filled
    overflow = page.evaluate("() => document.documentElement.scrollWidth - window.innerWidth")
    assert overflow <= 0, f"{overflow} px wider than a {width} px screen"
    # The header's links stay on screen.
    box = page.locator("a.docs").bounding_box()
    assert box is not None and box["x"] + box["width"] <= width
    # No axis title, tick label, stage label or legend entry runs into another or off its plot.
    assert page.evaluate(TEXT_COLLISIONS) == []
    assert _inside_window(page, "#slider")  # the slider is on screen at any width
    # The sticky slider card covers a strip, not the page, of one height whatever the stage:
    # the stage's sentence takes two lines on a narrow screen, three on a wide one, and shows
    # the rest on a click.
    sentence = page.locator("#stage-sentence")
    lines = page.evaluate(
        "() => { const s = document.getElementById('stage-sentence');"
        " return [s.clientHeight, s.scrollHeight, parseFloat(getComputedStyle(s).lineHeight)]; }"
    )
    height, full, line = lines
    assert abs(height - (2 if width <= 800 else 3) * line) <= 1, lines
    assert width > 480 or full > height, lines  # at 480 px this run's sentence is clamped
    if full > height:
        sentence.click()
        assert page.evaluate("() => document.getElementById('stage-sentence').clientHeight") >= full
        sentence.click()
    assert page.locator(".slider-card").bounding_box()["height"] <= 900 / 6


def test_an_empty_folder_welcomes_and_asks_nothing_about_runs(page, start_server, tmp_path):
    """No run yet: one card says how to train one into the folder; every run control is off;
    the page asks nothing about a run and logs nothing; a run that starts there opens."""
    from support.runs import short_config

    from cac_explain.training import Trainer

    (tmp_path / "empty").mkdir()
    server = start_server(tmp_path / "empty")
    problems = _problems(page)
    blocked = _only_this_machine(page)
    requests: list[str] = []
    page.on("request", lambda request: requests.append(request.url))
    page.goto(server.url + "/")
    page.wait_for_selector("body[data-ready=true]", state="attached", timeout=30_000)
    page.wait_for_timeout(1000)
    assert page.locator("#welcome").is_visible()
    assert "cac-explain train" in page.locator("#welcome").inner_text()
    for control in ("#slider", "#play", "#prev-stage", "#next-stage", "#intervention-run"):
        assert page.locator(control).is_disabled(), control
    for hidden in ("#timeline-plot", "#scene-card", "#slider", "#compare-card", "#export-menu"):
        assert page.locator(hidden).is_hidden(), hidden
    asked = [url for url in requests if "/api/" in url]
    assert sorted({url.split("/api/")[1] for url in asked}) == ["events", "runs", "sweeps"]
    assert not problems and not blocked, (problems, blocked)

    Trainer(short_config(), tmp_path / "empty" / "reach-cac").run()
    # The page follows the run's growth event by event; beside the other half of the suite on
    # 2 cores that can take longer than the run took to train.
    page.wait_for_function(
        "() => document.getElementById('position').innerText.startsWith('step 400 ')",
        timeout=90_000,
    )
    assert page.locator("#welcome").is_hidden() and page.locator("#slider").is_enabled()
    assert not problems, problems


def test_a_group_of_seeds_shows_its_band_stages_across_seeds_and_a_seed_picker(
    page, start_server, tmp_path
):
    """Three seeds of one variant: the page opens the median seed, the seeds card draws the mean
    with its band and says in how many seeds each change appears; picking a seed moves the page;
    a lone run of another algorithm has no card."""
    from support.runs import HAMMER_STAGE_WEIGHTS, RunBuilder, staged_seed_run, staged_weights

    # The three seeds stay open: they grow while the page shows them (a live study).
    seeds = [RunBuilder(tmp_path / "study" / f"hammer-cac-s{seed}", seed=seed) for seed in range(3)]
    for seed, run in enumerate(seeds):
        rows = staged_weights(HAMMER_STAGE_WEIGHTS, (8, 14, 10), noise=0.05, seed=seed)
        for i, weights in enumerate(rows):
            run.interval((i + 1) * 5000, weights)
            if i % 2 == 1:
                run.evaluation((i + 1) * 5000, mean_return=3.0 * i, success_rate=i / 31)
    staged_seed_run(tmp_path / "study" / "hammer-sac-s0", algo="sac", seed=9)
    server = start_server(tmp_path / "study")
    group = server.get("/api/groups").json()[0]
    problems = _problems(page)
    page.goto(server.url + "/")
    page.wait_for_selector("body[data-ready=true]", state="attached", timeout=30_000)
    page.wait_for_function("() => document.getElementById('group-plot').data?.length > 0")
    assert page.evaluate(NO_CLOUD_ACTIONS) == [], "a plot offers plotly's cloud upload"

    assert page.locator("#run-picker").input_value() == group["median_run_id"]
    assert page.locator("#group-seed").input_value() == group["median_run_id"]
    # These runs recorded neither intervals nor per-dimension entropy: the panels say so in
    # words instead of drawing empty axes.
    assert "no bootstrap intervals recorded" in page.locator("#timeline-note").inner_text()
    assert page.locator("#exploration-plot").is_hidden()
    assert "no per-dimension entropy" in page.locator("#exploration-empty").inner_text()
    assert "raw, not standardized" in page.locator("#observations-title").inner_text()
    assert "3 seeds" in page.locator("#group-title").inner_text()
    assert (
        "each seed's own lines: click it in the legend" in page.locator("#group-title").inner_text()
    )
    # The slider's step is marked over the seeds as on the timeline, and follows the slider.
    cursor = "() => document.getElementById('group-plot').layout.shapes.at(-1)"
    step = int(page.evaluate("() => new URLSearchParams(location.hash.slice(1)).get('step')"))
    assert page.evaluate(cursor)["x0"] == step
    page.locator("#slider").focus()
    page.keyboard.press("Home")
    page.wait_for_function(f"() => {cursor}().x0 < {step}")
    page.keyboard.press("End")
    page.wait_for_function(f"() => {cursor}().x0 === {step}")
    bands = page.evaluate(
        "() => document.getElementById('group-plot').data.filter(t => t.fill === 'tonexty').length"
    )
    assert bands == 4  # one per action dimension
    seed_entries = page.evaluate(
        "() => document.getElementById('group-plot').data"
        ".filter(t => t.showlegend !== false && t.name.startsWith('seed ')).map(t => t.name)"
    )
    assert seed_entries == ["seed 0", "seed 1", "seed 2"]
    # The legend lists the dimensions, then the seeds; the success panel keeps the scale 0-1.
    legend = page.evaluate(
        "() => document.getElementById('group-plot').data"
        ".filter(t => t.showlegend !== false).map(t => t.name)"
    )
    assert legend[4:] == ["seed 0", "seed 1", "seed 2"], legend
    assert len(legend) == 7 and not any(name.startswith("seed") for name in legend[:4]), legend
    success_axis = page.evaluate(
        "() => document.getElementById('group-progress').layout.yaxis.range"
    )
    assert success_axis == [-0.03, 1.05]
    stages = page.locator("#group-stages li").all_inner_texts()
    assert len(stages) == 3 and all(s.endswith("in 3 of 3 seeds") for s in stages[1:])
    # Named for what they are: the group's, cut on the mean, not the shown run's "Stage k".
    assert [s.split(":")[0] for s in stages] == ["Group stage 1", "Group stage 2", "Group stage 3"]
    # The group for a paper, as `cac-explain export RUN --what group` writes it.
    files = page.evaluate(DOWNLOAD_ALL, "#group-files a[download]")
    assert [href.rsplit("/", 1)[1] for href, _, _ in files] == [
        "export.pdf", "export.pdf?size=double", "export.svg", "export.png", "export.csv",
        "export.txt",
    ]  # fmt: skip
    assert all(status == 200 and size for _, status, size in files), files

    # The seeds grow: the card follows (redrawn within about ten seconds).
    for run in seeds:
        for step in range(165_000, 195_000, 5000):
            run.interval(step, HAMMER_STAGE_WEIGHTS[2])
        run.close()
    page.wait_for_function(
        "() => document.getElementById('group-plot').data[0].x.length === 38", timeout=40_000
    )

    other = next(run_id for run_id in group["run_ids"] if run_id != group["median_run_id"])
    page.select_option("#group-seed", other)
    page.wait_for_function(f"() => location.hash.includes('run={other}')")
    assert page.locator("#run-picker").input_value() == other
    assert not page.locator("#group-card").is_hidden()

    lone = next(run["id"] for run in server.get("/api/runs").json() if run["algo"] == "sac")
    page.select_option("#run-picker", lone)
    page.wait_for_function("() => document.getElementById('group-card').hidden")
    assert not problems, problems


def test_the_check_card_shows_a_groups_stage_checks_and_a_stored_check(
    page, start_server, tmp_path
):
    """Two seeds with checks stored at every stage start: the check card says what they add up
    to over (seed, stage) pairs and plots each pair; at a checked checkpoint the stored check is
    shown at once, with its number of episodes."""
    from support.runs import checked_study

    checked = checked_study(tmp_path / "study")
    server = start_server(tmp_path / "study")
    problems = _problems(page)
    step = checked["hammer-cac-s0"][1]
    page.goto(f"{server.url}/#run=hammer-cac-s0&step={step}")
    page.wait_for_selector("body[data-ready=true]", state="attached", timeout=30_000)
    page.wait_for_function(
        "() => document.getElementById('intervention-group-plot').data?.length > 0"
    )
    sentence = page.locator("#intervention-group-sentence").inner_text()
    assert "Spearman rho" in sentence and "(seed, stage) pairs" in sentence
    points = page.evaluate(
        "() => document.getElementById('intervention-group-plot').data"
        ".reduce((n, t) => n + t.y.filter((v) => v !== null).length, 0)"
    )
    (group,) = server.get("/api/groups").json()
    checks = server.get(f"/api/groups/{group['id']}").json()["checks"]
    assert points == sum(pair["rho"] is not None for pair in checks["pairs"])  # one dot a pair
    page.wait_for_function(
        "() => document.getElementById('intervention-status').innerText"
        ".includes('stored in the run')"
    )
    assert page.locator("#intervention-episodes").input_value() == "10"
    assert not problems, problems


@pytest.mark.slow
def test_a_newcomer_walk_on_the_shipped_runs(page, start_server, tmp_path):
    """What a newcomer does on the shipped hammer study (copies, so their renders stay out of the
    repository): drag the slider across many un-rendered checkpoints and stop; the frame of the
    checkpoint stopped on comes next, before those the drag passed; read the seeds card
    (band, seed picker, "in k of n seeds") once the study has two seeds; toggle the progress
    signals; switch runs while the scene loads; download every item of the export menu and of
    the compare card; open a run whose task has no scene. No console errors, no failed
    requests."""
    import shutil
    import time

    from support.runs import SHIPPED_STUDY, tiny_pendulum_config

    from cac_explain.training import Trainer

    study = sorted(SHIPPED_STUDY.glob("hammer-v3-*"))
    for path in study:
        copy = tmp_path / "runs" / path.name
        shutil.copytree(path, copy, ignore=shutil.ignore_patterns("rollouts"))
    seeds = len(study) // 2
    Trainer(tiny_pendulum_config(), tmp_path / "runs" / "pendulum").run()
    server = start_server(tmp_path / "runs")
    runs = {run["name"]: run["id"] for run in server.get("/api/runs").json()}
    cac = runs["hammer-v3-cac-s0"]
    checkpoints = [c["step"] for c in server.get(f"/api/runs/{cac}/checkpoints").json()]
    # One render alone, of a checkpoint the walk does not stop on, after a first one that pays
    # the server's one-time costs (MuJoCo, EGL): the yardstick.
    for checkpoint in checkpoints[:2]:
        started = time.monotonic()
        server.post(f"/api/runs/{cac}/scenes/{checkpoint}/render")
        while not server.get(f"/api/runs/{cac}/scenes/{checkpoint}").json()["rendered"]:
            assert time.monotonic() - started < 180
            time.sleep(0.2)
    one_render = time.monotonic() - started

    problems = _problems(page)
    renders_asked: list[int] = []  # the checkpoints of this run the page asked to render

    def note_render(request) -> None:
        url = request.url
        if request.method == "POST" and f"/runs/{cac}/scenes/" in url and url.endswith("/render"):
            renders_asked.append(int(url.split("/scenes/")[1].split("/")[0]))

    page.on("request", note_render)
    page.set_viewport_size({"width": 1400, "height": 900})
    page.goto(f"{server.url}/#run={cac}")
    page.wait_for_selector("body[data-ready=true]", state="attached", timeout=30_000)
    intervals = int(page.locator("#slider").get_attribute("max"))
    walk = list(range(intervals, intervals // 3, -max(1, intervals // 20)))
    # The slider card holds still under the pointer: the same place and size, and the same
    # track, at every step of the drag (rendered checkpoint or not, one-line stage or long).
    boxes = set()
    for index in walk:  # a drag from the end back towards the first third, about 2 s
        page.locator("#slider").fill(str(index))
        page.wait_for_timeout(100)
        boxes.add(page.evaluate(SLIDER_BOXES))
    stopped = time.monotonic()
    # The address names the slider's step at once; the position line follows once the page has
    # its interval (read before, on a busy machine it can still name a step the drag passed).
    step = int(page.evaluate("() => new URLSearchParams(location.hash.slice(1)).get('step')"))
    _position_is(page, step)
    shown = max(c for c in checkpoints if c <= step)
    _wait_for_frame(page, shown)
    stop_to_frame = time.monotonic() - stopped
    print(f"one render {one_render:.1f} s; slider stop to its frame {stop_to_frame:.1f} s")
    # The scene says what it replays, and where the evaluation at its checkpoint played another
    # episode, that it did and why the two can differ.
    scene = server.get(f"/api/runs/{cac}/scenes/{shown}").json()
    said = page.locator("#scene-status").inner_text()
    assert (
        f"(the saved checkpoint replayed: float16 weights, deterministic, reset seed "
        f"{scene['reset_seed']})" in said
    ), said
    evaluation = server.get(f"/api/runs/{cac}/intervals/{step}").json()["evaluation"]
    differs = (
        evaluation is not None
        and evaluation["step"] == shown
        and (
            (evaluation["success_rate"] > 0) != scene["succeeded"]
            or abs(evaluation["mean_return"] - scene["episode_return"])
            > 0.01 * max(1.0, abs(evaluation["mean_return"]))
        )
    )
    assert ("it ran the training-time policy, not the saved float16 weights" in said) == differs
    # The checkpoint stopped on went next, before those the drag passed: at most the one being
    # rendered as the drag reached it can have finished (a render takes seconds, these reads
    # less). A bound on the time itself would measure the machine, not the queue.
    passed = [c for c in checkpoints if c > shown]
    finished = [c for c in passed if server.get(f"/api/runs/{cac}/scenes/{c}").json()["rendered"]]
    assert len(finished) <= 1, (shown, finished, stop_to_frame, one_render)

    # The renders the page asked for and moved past were dropped, not left queued behind the
    # stop (one rendering stops at its next block of frames).
    def still_wanted() -> list[int]:
        jobs = {c: server.get(f"/api/runs/{cac}/scenes/{c}").json()["job"] for c in renders_asked}
        return [c for c, job in jobs.items() if c != shown and job and job["state"] in (
            "queued", "running")]  # fmt: skip

    assert len(set(renders_asked)) > 1, renders_asked  # the drag asked for several
    deadline = time.monotonic() + 60
    while still_wanted():
        assert time.monotonic() < deadline, still_wanted()
        time.sleep(0.2)
    assert len(boxes) == 1, boxes
    # The slider and the scene it stopped on share the first screen; the scene plays.
    assert _inside_window(page, "#slider") and _inside_window(page, "#scene-frame")
    play = page.locator("#scene-body .frame-controls button")
    play.click()
    page.wait_for_function(
        f"() => /scenes\\/{shown}\\/frames\\/([1-9]\\d*)$/.test("
        "document.getElementById('scene-frame').src)"
    )
    play.click()  # paused, its frame on screen, before the walk goes on
    page.wait_for_function("() => document.getElementById('scene-frame').complete")
    # The check card shows the study's stored stage checks: every (seed, stage) pair of the group.
    page.wait_for_function(
        "() => document.getElementById('intervention-group-plot').data?.length > 0"
    )
    (group,) = [g for g in server.get("/api/groups").json() if cac in g["run_ids"]]
    checks = server.get(f"/api/groups/{group['id']}").json()["checks"]
    assert checks["done"] == checks["expected"] > 0  # every pair was checked before shipping
    assert page.locator("#intervention-group-sentence").inner_text() == checks["sentence"]
    bands = page.evaluate(
        "() => document.getElementById('intervention-group-plot').layout.shapes"
        ".filter(s => s.type === 'rect').map(s => [s.y0, s.y1])"
    )
    assert bands == [checks["seed_ci"], checks["ci"]]  # over seeds (wider), over pairs

    if seeds >= 2:
        # The seeds card: each dimension's mean over seeds with its band, a legend entry and a
        # picker entry per seed, and every group stage counted over the seeds.
        page.wait_for_function("() => document.getElementById('group-plot').data?.length > 0")
        assert f"{seeds} seeds" in page.locator("#group-title").inner_text()
        bands = page.evaluate(
            "() => document.getElementById('group-plot').data"
            ".filter(t => t.fill === 'tonexty').length"
        )
        assert bands == 4
        seed_entries = page.evaluate(
            "() => document.getElementById('group-plot').data"
            ".filter(t => t.showlegend !== false && t.name.startsWith('seed ')).map(t => t.name)"
        )
        assert seed_entries == [f"seed {seed}" for seed in range(seeds)]
        picker = page.locator("#group-seed option").all_inner_texts()
        assert len(picker) == seeds
        # Under the weights, every success signal over seeds, each named: the evaluations', the
        # training episodes' and the two post hoc protocols' (the study ships them).
        progress = page.evaluate(
            "() => document.getElementById('group-progress').data"
            ".filter(t => t.showlegend !== false).map(t => t.name)"
        )
        assert progress == [
            "evaluation success (deterministic) (mean over seeds)",
            "training-episode success (mean over seeds)",
            "post hoc: stochastic, own configuration (mean over seeds)",
            "post hoc: deterministic, held-out configurations (mean over seeds)",
        ], progress
        stages = page.locator("#group-stages li").all_inner_texts()
        assert stages and all(
            re.search(rf"in [0-{seeds}] of {seeds} seeds$", stage) for stage in stages[1:]
        ), stages
        # Another seed, picked on the card, opens at the same step (the seeds share their
        # schedule) with its own scene, which plays; the keyboard is back on the slider.
        before = int(page.evaluate("() => new URLSearchParams(location.hash.slice(1)).get('step')"))
        other = runs["hammer-v3-cac-s1"]
        page.select_option("#group-seed", other)
        page.wait_for_function(f"() => location.hash.includes('run={other}')")
        step = int(page.evaluate("() => new URLSearchParams(location.hash.slice(1)).get('step')"))
        assert step == before
        assert page.evaluate("() => document.activeElement.id") == "slider"
        # Picking on the card scrolled the page (the sticky card moved): its size held.
        (dragged,) = boxes
        switched = page.evaluate(SLIDER_BOXES)
        assert [box.split()[2:] for box in switched.split(" | ")] == [
            box.split()[2:] for box in dragged.split(" | ")
        ], (dragged, switched)
        checkpoint = max(c for c in checkpoints if c <= step)  # the seeds share the schedule
        _wait_for_frame(page, checkpoint, run=other)
        play.click()
        page.wait_for_function(
            f"() => /{other}\\/scenes\\/{checkpoint}\\/frames\\/([1-9]\\d*)$/.test("
            "document.getElementById('scene-frame').src)",
            timeout=60_000,
        )
        play.click()
        page.wait_for_function("() => document.getElementById('scene-frame').complete")

    page.locator("#show-signals").check()
    page.wait_for_function(
        "() => document.getElementById('timeline-plot').data"
        ".some(t => t.name === 'evaluation success (deterministic)')"
    )
    # The shipped study's post hoc evaluations (every checkpoint), each named.
    posthoc = page.evaluate(
        "() => document.getElementById('timeline-plot').data"
        ".filter(t => (t.name || '').startsWith('post hoc')).map(t => [t.name, t.x, t.customdata])"
    )
    assert [name for name, _, _ in posthoc] == [
        "post hoc: stochastic policy, own configuration",
        "post hoc: deterministic, held-out configurations",
    ]
    assert all(len(steps) == 20 and steps[-1] == 500_000 for _, steps, _ in posthoc)
    assert all(episodes == 20 for _, _, cells in posthoc for _, episodes in cells)
    # Half way along the run shown now (another seed's, where the seeds card picked one).
    halfway = int(page.locator("#slider").get_attribute("max")) // 2
    page.locator("#slider").fill(str(halfway))  # a new scene starts loading ...
    page.select_option("#run-picker", runs["hammer-v3-sac-s0"])  # ... and the run changes
    page.wait_for_function(
        "() => document.getElementById('run-picker').value.includes('sac')"
        " && document.getElementById('scene-title').innerText.includes('checkpoint')"
    )
    page.wait_for_timeout(1000)

    # Every download the page offers for this run, the seeds card's and the compare card's,
    # answers with a file.
    page.wait_for_function(
        "() => document.querySelectorAll('#export-menu a[download]').length >= 13"
        " && document.querySelectorAll('#compare-files a[download]').length >= 20"
        " && document.querySelectorAll('#group-files a[download]').length === 6"
    )
    downloads = page.evaluate(
        DOWNLOAD_ALL,
        "#export-menu a[download], #compare-files a[download], #group-files a[download]",
    )
    assert len(downloads) >= 39
    empty = [(href, status, size) for href, status, size in downloads if status != 200 or not size]
    assert not empty, empty

    # A run whose task has no scene: the panel says why at once, and nothing fails.
    page.select_option("#run-picker", runs["pendulum"])
    page.wait_for_function(
        "() => document.getElementById('scene-body').innerText.includes('no physics simulator')"
    )
    page.locator("#slider").focus()
    page.keyboard.press("Home")
    page.wait_for_timeout(1000)
    assert "no physics simulator" in page.locator("#scene-body").inner_text()
    assert not problems, problems


def test_every_place_that_shows_a_stage_numbers_it_alike(page, start_server, tmp_path):
    """One run with its stage checks stored: the timeline's stage labels, the sentence under the
    slider, the check card and the stages export all number the run's stages (/stages) 1..n
    over the same spans."""
    import csv
    import io

    from support.runs import checked_study

    checked_study(tmp_path / "study", seeds=1)
    server = start_server(tmp_path / "study")
    problems = _problems(page)
    stages = server.get("/api/runs/hammer-cac-s0/stages").json()["stages"]
    assert len(stages) >= 3
    page.goto(f"{server.url}/#run=hammer-cac-s0&step=1")
    page.wait_for_selector("body[data-ready=true]", state="attached", timeout=30_000)

    labels = page.evaluate(
        "() => document.getElementById('timeline-plot').layout.annotations.map(a => [a.text, a.x])"
    )
    assert [text.removeprefix("stage ") for text, _ in labels] == [
        str(i + 1) for i in range(len(stages))
    ]
    for (_, x), stage in zip(labels, stages, strict=True):
        assert stage["start_step"] <= x <= stage["end_step"]

    page.locator("#slider").focus()
    page.keyboard.press("Home")
    for number, stage in enumerate(stages, start=1):
        if number > 1:
            page.keyboard.press("PageDown")
        page.wait_for_function(
            "(n) => document.getElementById('stage-sentence').innerText.startsWith(`Stage ${n} `)",
            arg=number,
        )
        sentence = page.locator("#stage-sentence").inner_text()
        assert sentence.startswith(f"Stage {number} of {len(stages)}: "), sentence
        step = int(page.locator("#position").inner_text().split()[1].replace(",", ""))
        assert stage["start_step"] < step <= stage["end_step"]

    page.wait_for_function(
        "() => document.getElementById('intervention-group-plot').data?.length > 0"
    )
    categories = page.evaluate(
        "() => document.getElementById('intervention-group-plot').layout.xaxis.categoryarray"
    )

    def short(step):  # the page's formatStepShort: 255000 as "255k"
        for scale, suffix in ((10**6, "M"), (10**3, "k")):
            if step >= scale:
                return f"{step / scale:.4g}{suffix}"
        return str(step)

    assert categories == [
        f"stage {i + 1}<br>{short(s['start_step'])}-{short(s['end_step'])}"
        for i, s in enumerate(stages)
    ]
    table = server.get("/api/runs/hammer-cac-s0/exports/stages.csv").body.decode()
    rows = list(csv.DictReader(io.StringIO(table)))
    assert [(int(r["stage"]), int(r["start_step"]), int(r["end_step"])) for r in rows] == [
        (i + 1, s["start_step"], s["end_step"]) for i, s in enumerate(stages)
    ]
    assert not problems, problems


# An export added in one place, the export table (`export.formats.add_export`), by an extension.
TOY_EXPORT = """
from pathlib import Path
from cac_explain.export.formats import Export, FileFormat, add_export

def write_toy(run, what, fmt, out, options):
    data = f"toy export of {run.path.name}".encode()
    if out is None:
        return data
    Path(out).write_bytes(data)
    return Path(out)

add_export(Export("timeline", "toy", "__main__:write_toy", menu="Toys", label="Toy text"),
           FileFormat("text/plain; charset=utf-8"))
"""


def test_an_export_added_to_the_table_reaches_the_cli_the_server_and_the_menu(page, trained_run):
    import subprocess
    import sys

    from support.server import Server

    cli = (
        TOY_EXPORT + "\nimport sys\nfrom cac_explain.cli import main\nsys.exit(main(sys.argv[1:]))"
    )
    helped = subprocess.run([sys.executable, "-c", cli, "export", "--help"],
                            capture_output=True, text=True, check=True)  # fmt: skip
    assert "toy" in helped.stdout and "timeline: csv | json | parquet" in helped.stdout
    written = subprocess.run([sys.executable, "-c", cli, "export", str(trained_run), "--format",
                              "toy", "--out", "-"], capture_output=True, text=True)  # fmt: skip
    assert written.returncode == 0, written.stderr
    assert written.stdout == f"toy export of {trained_run.name}"
    with Server(trained_run, setup=TOY_EXPORT) as server:
        (run_id,) = [run["id"] for run in server.get("/api/runs").json()]
        options = server.get(f"/api/runs/{run_id}/exports").json()
        toy = next(o for o in options if o["format"] == "toy")
        assert (toy["menu"], toy["label"], toy["media_type"]) == (
            "Toys",
            "Toy text",
            "text/plain; charset=utf-8",
        )
        download = server.get(toy["url"])
        assert download.status == 200 and download.body == f"toy export of {run_id}".encode()
        page.goto(server.url + "/")
        page.wait_for_selector("body[data-ready=true]", state="attached", timeout=30_000)
        page.locator("#export-menu summary").click()
        link = page.locator("#export-menu a", has_text="Toy text")
        link.wait_for(timeout=10_000)
        assert link.get_attribute("href").endswith("/exports/timeline.toy")
        headings = page.evaluate(
            "() => [...document.querySelectorAll('#export-menu .export-group')]"
            ".map(e => e.textContent)"
        )
        assert headings == ["Paper figure", "Timeline data", "Metrics", "Stages", "Rerun", "Toys"]


def test_a_panel_added_to_the_list_is_drawn_and_follows_the_slider(page, trained_run, tmp_path):
    """A toy card added to a copy of the page in one place (docs/extending.md, "A new panel":
    its module, its element, its row in app.js's list), served with `serve --page`: Chromium
    draws it and the page calls it with the run and each step the slider shows."""
    from support.page import page_with_toy_panel
    from support.server import Server

    folder = page_with_toy_panel(tmp_path / "page")
    with Server(trained_run, "--page", folder) as server:
        problems = _problems(page)
        page.goto(server.url + "/")
        page.wait_for_selector("body[data-ready=true]", state="attached", timeout=30_000)
        run_id = page.locator("#run-picker").input_value()
        toy = page.locator("#toy-step")
        page.wait_for_function(
            "(text) => document.getElementById('toy-step').innerText === text",
            arg=f"{run_id} at step 400",
        )
        assert toy.is_visible() and page.locator("#toy-card").bounding_box()["height"] > 0
        page.locator("#slider").focus()
        page.keyboard.press("Home")
        _position_is(page, 100)
        assert toy.inner_text() == f"{run_id} at step 100"
        page.keyboard.press("ArrowRight")
        _position_is(page, 200)
        assert toy.inner_text() == f"{run_id} at step 200"
        assert not problems, problems


# The distinct heights at which the lines of an element's text start.
LINE_TOPS = """(selector) => {
  const range = document.createRange();
  range.selectNodeContents(document.querySelector(selector));
  return [...new Set([...range.getClientRects()].map((r) => Math.round(r.top)))];
}"""


def _terms_source_is(page, text: str) -> None:
    page.wait_for_function(
        "(text) => document.getElementById('terms-source').innerText === text", arg=text
    )


def test_the_reward_terms_card_splits_hammers_weights_by_term_and_follows_the_slider(
    page, start_server, tmp_path
):
    """On a served copy of a shipped hammer run, with the post hoc term fits it ships at every
    checkpoint: the three terms beside the total, said to be split by term and not summed (they
    multiply), the checkpoint each slider step shows with what its figure rests on, a term over
    training, and the stage's sentence naming the term whose coefficient moved with a weight."""
    import shutil

    from support.runs import shipped_run

    copy = tmp_path / "served" / "hammer-v3-cac-s2"
    shutil.copytree(shipped_run("cac", 2), copy, ignore=shutil.ignore_patterns("rollouts"))
    server = start_server(copy.parent)
    terms = server.get("/api/runs/hammer-v3-cac-s2/terms").json()
    fitted = terms["post_hoc"]["steps"]
    assert fitted == list(range(25_000, 500_001, 25_000))  # the study ships every checkpoint's
    blocked = _only_this_machine(page)
    problems = _problems(page)
    page.set_viewport_size({"width": 1400, "height": 900})
    page.goto(server.url + "/")
    page.wait_for_selector("body[data-ready=true]", state="attached", timeout=60_000)
    source = page.locator("#terms-source")
    _terms_source_is(page, "(post hoc: checkpoint 500,000)")
    bars = "() => document.getElementById('terms-split-plot').data.map(t => [t.name, t.y])"
    drawn = page.evaluate(bars)
    assert [name.split(" (")[0] for name, _ in drawn] == [
        "total reward", "grasp_reward", "in_place_reward", "reward_quat",
    ]  # fmt: skip
    names = terms["action_names"]
    grasp = terms["post_hoc"]["terms"]["grasp_reward"]["weights"]
    assert drawn[1][1] == [grasp[name][-1] for name in names]
    combination = page.locator("#terms-combination").inner_text()
    assert combination.startswith("Split by term, not a sum: the terms do not add up")
    assert "(2 grasp_reward + 6 in_place_reward) x reward_quat" in combination
    basis = page.locator("#terms-split-basis").inner_text()
    assert "checkpoint 500,000, on its own exploring rollouts: N_c = 5,000 transitions" in basis
    assert "the 90% bootstrap interval over 40 resamples of those transitions, not over seeds" in (
        basis
    )
    # The last stage's sentence names the term that moved with the gripper's weight, as the
    # stages API says it.
    stages = server.get("/api/runs/hammer-v3-cac-s2/stages").json()["stages"]
    assert "with in_place_reward's post hoc coefficient" in stages[-1]["sentence"]
    page.wait_for_function(
        "(text) => document.getElementById('stage-sentence').innerText.endsWith(text)",
        arg=stages[-1]["sentence"],
    )
    # A step between two fits shows the one before it, and says so.
    page.locator("#slider").focus()
    page.keyboard.press("ArrowLeft")
    _position_is(page, 495000)
    _terms_source_is(page, "(post hoc: checkpoint 475,000)")
    assert "the latest at or before step 495,000" in page.locator("#terms-split-basis").inner_text()
    assert page.evaluate(bars)[1][1] == [grasp[name][-2] for name in names]
    page.keyboard.press("Home")
    _position_is(page, 5000)
    # Before the first checkpoint no policy stands for the step: a later one is not shown.
    assert "checkpoint none yet (first at 25,000)" in page.locator("#position").inner_text()
    page.wait_for_function(
        "() => document.getElementById('scene-body').innerText === 'No policy checkpoint this "
        "early in training: the first is at step 25,000.'"
    )
    _terms_source_is(page, "(no fit at or before step 5,000)")
    assert not page.locator("#terms-split-plot").is_visible()
    assert "the first is at step 25,000" in page.locator("#terms-split-basis").inner_text()
    # One term over training: its weights per dimension at the fitted checkpoints.
    page.locator("#terms-term").select_option("in_place_reward")
    in_place = terms["post_hoc"]["terms"]["in_place_reward"]["weights"]
    page.wait_for_function(
        "(y) => document.getElementById('terms-timeline-plot').data[0].y.join() === y.join()",
        arg=in_place[names[0]],
    )
    assert page.evaluate(
        "() => document.getElementById('terms-timeline-plot').data.map(t => t.x)"
    ) == [fitted] * len(names)
    timeline_basis = page.locator("#terms-timeline-basis").inner_text()
    assert timeline_basis.startswith("in_place_reward: 20 fits on each checkpoint's own")
    assert "N_c = 5,000 transitions each" in timeline_basis and "not over seeds" in timeline_basis
    page.keyboard.press("End")
    _position_is(page, 500000)
    page.locator("#terms-card").scroll_into_view_if_needed()
    page.wait_for_timeout(500)
    assert [found for found in page.evaluate(TEXT_COLLISIONS) if found.startswith("terms")] == []
    assert source.inner_text() == "(post hoc: checkpoint 500,000)"
    assert not blocked, blocked
    assert not problems, problems


def test_the_reward_terms_card_of_a_run_without_terms_says_why_in_one_line(page, server):
    problems = _problems(page)
    page.goto(server.url + "/")
    page.wait_for_selector("body[data-ready=true]", state="attached", timeout=30_000)
    empty = page.locator("#terms-empty")
    empty.wait_for(state="visible")
    assert empty.inner_text() == (
        "No reward terms: metaworld/reach-v3 declares none (docs/causal.md names the tasks that "
        "do)."
    )
    # One line on the screen too: every piece of the sentence starts at the same height.
    tops = page.evaluate(LINE_TOPS, "#terms-empty")
    assert len(tops) == 1, tops
    assert not page.locator("#terms-body").is_visible()
    assert not page.locator("#terms-term").is_visible()
    assert not problems, problems


def test_the_first_screen_says_what_the_study_shows(page, start_server, tmp_path):
    """The shipped study served: before any card, the summary gives the design in one line, the
    README's result from the comparison's own numbers (not shown better, P with its interval,
    the seeds a difference would need), which seed is on screen and why, and how to read a
    weight, with a way to the seeds card; all on the first screen at 1400x900."""
    import shutil

    from support.runs import SHIPPED_STUDY

    for path in sorted(SHIPPED_STUDY.glob("hammer-v3-*")):
        shutil.copytree(
            path, tmp_path / "study" / path.name, ignore=shutil.ignore_patterns("rollouts")
        )
    server = start_server(tmp_path / "study")
    comparison = server.get("/api/comparison").json()
    (cac_vs_sac,) = [p for p in comparison["improvement"] if p["variant_x"] == "cac"]
    problems = _problems(page)
    page.set_viewport_size({"width": 1400, "height": 900})
    page.goto(server.url + "/")
    page.wait_for_selector("body[data-ready=true]", state="attached", timeout=60_000)
    page.wait_for_function("() => document.getElementById('summary-card').dataset.ready")
    design = page.locator("#summary-design").inner_text()
    assert design == (
        "6 runs: metaworld/hammer-v3; cac and sac, 3 seeds each; a budget of 500,000 steps."
    )
    result = page.locator("#summary-result").inner_text()
    # The README's numbers, read here from the same computation.
    assert result.startswith("On 3 and 3 seeds cac is not shown to be better than sac, nor sac")
    assert f"P(cac > sac) = {cac_vs_sac['probability']:.3f}" == "P(cac > sac) = 0.556"
    assert "P(cac > sac) = 0.556 [0.167, 1.000]" in result and "under-covers" in result
    assert "final success (the training-time evaluations' success rate" in result
    assert "Mean 0.267 against 0.067 (seeds' range [0.000, 0.800] and [0.000, 0.200])" in result
    assert "Median and IQM are the same numbers here" in result
    assert "one of 0.1 would need 179 seeds per variant" in result
    (group,) = [g for g in server.get("/api/groups").json() if g["variant"] == "cac"]
    shown = page.locator("#summary-shown").inner_text()
    median = next(
        r["name"] for r in server.get("/api/runs").json() if r["id"] == group["median_run_id"]
    )
    assert shown == (
        f"On screen: {median}, the median of its 3 seeds by final success (the seeds card picks "
        "another)."
    )
    assert (
        "1 is uniform; above 1 CAC keeps up the exploration"
        in page.locator("#summary-card").inner_text()
    )
    assert _inside_window(page, "#summary-card")
    page.locator("#summary-to-seeds").click()
    page.wait_for_function(
        "() => { const r = document.getElementById('group-card').getBoundingClientRect();"
        " return r.top >= 0 && r.top < window.innerHeight; }"
    )
    assert not problems, problems


def test_an_imported_log_shows_its_order_and_says_it_has_no_policy(page, start_server, tmp_path):
    """A log of transitions imported as a run: the timeline's axis counts its transitions, and
    the scene and the interventional check say the run has no policy rather than "not yet"."""
    import numpy as np

    from cac_explain.importers.dataset import import_dataset

    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, size=(3000, 2))
    log = {"observations": rng.normal(size=(3000, 2)), "actions": actions,
           "rewards": 1.5 * actions[:, 0] + rng.laplace(scale=0.1, size=3000)}  # fmt: skip
    np.savez(tmp_path / "log.npz", **log)
    import_dataset(tmp_path / "log.npz", tmp_path / "runs" / "log", window=1000)
    server = start_server(tmp_path / "runs")
    problems = _problems(page)
    page.goto(server.url + "/")
    page.wait_for_selector("body[data-ready=true]", state="attached", timeout=30_000)
    page.locator("#intervention-status", has_text="no policy").wait_for(
        state="attached", timeout=30_000
    )
    assert page.locator("#intervention-status").inner_text() == (
        "no policy to perturb: the run was imported without one"
    )
    assert page.locator("#scene-body").inner_text() == (
        "No policy: the run was imported without one, so there is no rollout to show."
    )
    axis = page.evaluate("() => document.getElementById('timeline-plot').layout.xaxis.title.text")
    assert axis == "transitions (the data's order)"
    assert page.locator("#intervention-run").is_disabled()
    assert not problems, problems
