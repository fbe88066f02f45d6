"""Screenshot of the dashboard on the shipped runs (or given runs), for the README.

Starts `cac-explain serve` on a free port, opens the page in Debian's headless chromium through
Playwright, moves the slider to the interval nearest `--step`, waits for the scene's frame, saves
a PNG of the page, or with `--card ID` of that card alone once its plot is drawn (`group-card`:
the seeds card of a study).
Usage: python scripts/screenshot_dashboard.py [RUN_OR_FOLDER ...] [--step S] [--intervene K]
[--card ID] [--out PNG]
"""

from __future__ import annotations

import argparse
import json
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

from playwright.sync_api import sync_playwright

REPO = Path(__file__).resolve().parents[1]
CHROMIUM_ARGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
]  # fmt: skip
FRAME_LOADED = """() => {
    const image = document.getElementById('scene-frame');
    return image && image.complete && image.naturalWidth > 0 && image.src.includes('/frames/');
}"""


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def nearest_interval(url: str, step: int) -> int:
    """Slider position (timeline index) of the first run's interval nearest `step`."""
    runs = json.load(urllib.request.urlopen(url + "/api/runs"))
    run_id = runs[0]["id"]
    timeline = json.load(urllib.request.urlopen(f"{url}/api/runs/{run_id}/timeline"))
    steps = timeline["steps"]
    return min(range(len(steps)), key=lambda i: abs(steps[i] - step))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", nargs="*", type=Path)
    parser.add_argument("--step", type=int, help="env step to show (default: the newest)")
    parser.add_argument("--frame", type=int, default=150, help="rollout frame to show")
    parser.add_argument("--out", type=Path, default=REPO / "docs" / "dashboard.png")
    parser.add_argument("--timeout", type=float, default=300.0, help="seconds to wait for a render")
    parser.add_argument("--intervene", type=int, metavar="EPISODES",
                        help="also run the interventional check, this many episodes")  # fmt: skip
    parser.add_argument("--card", help="id of the one card to shoot (e.g. group-card)")
    args = parser.parse_args()

    port = free_port()
    command = [sys.executable, "-m", "cac_explain", "serve", *map(str, args.runs)]
    command += ["--port", str(port)]
    server = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    url = f"http://127.0.0.1:{port}"
    try:
        for _ in range(300):
            try:
                urllib.request.urlopen(url + "/api/runs", timeout=1)
                break
            except OSError:
                time.sleep(0.1)
        with sync_playwright() as playwright, tempfile.TemporaryDirectory() as profile:
            browser = playwright.chromium.launch_persistent_context(
                profile,
                executable_path="/usr/bin/chromium",
                args=CHROMIUM_ARGS,
                headless=True,
                viewport={"width": 1400, "height": 1250},
            )
            page = browser.new_page()
            page.goto(url + "/")
            page.wait_for_selector("body[data-ready=true]", state="attached", timeout=60_000)
            if args.step is not None:
                page.evaluate(
                    "(index) => { const s = document.getElementById('slider');"
                    " s.value = String(index); s.dispatchEvent(new Event('input')); }",
                    nearest_interval(url, args.step),
                )
            page.wait_for_function(FRAME_LOADED, timeout=args.timeout * 1000)
            if args.intervene:
                page.select_option("#intervention-episodes", str(args.intervene))
                page.locator("#intervention-run").click()
                page.wait_for_function(
                    "() => document.getElementById('intervention-status').innerText"
                    ".includes('Spearman')",
                    timeout=args.timeout * 1000,
                )
            page.locator("#scene-body input[type=range]").fill(str(args.frame))
            page.wait_for_timeout(2500)  # the frame and the Viser iframe draw
            args.out.parent.mkdir(parents=True, exist_ok=True)
            if args.card:
                card = page.locator(f"#{args.card}")
                page.wait_for_function(
                    "(id) => document.querySelector(`#${id} .js-plotly-plot`)?.data?.length > 0",
                    arg=args.card,
                    timeout=args.timeout * 1000,
                )
                card.scroll_into_view_if_needed()
                page.wait_for_timeout(1000)
                card.screenshot(path=str(args.out))
            else:
                page.screenshot(path=str(args.out), full_page=True)
            browser.close()
    finally:
        server.terminate()
        server.wait(timeout=10)
    print(args.out)


if __name__ == "__main__":
    main()
