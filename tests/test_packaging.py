"""The package as a user installs it: a wheel (and an sdist) built from the tree, the wheel
installed without -e into a fresh virtual environment that reuses this one's dependencies."""

from __future__ import annotations

import fcntl
import json
import re
import subprocess
import sys
import sysconfig
import threading
import urllib.request
import zipfile
from pathlib import Path

import pytest

from cac_explain import __version__

ROOT = Path(__file__).resolve().parents[1]
SHIPPED_RUN = ROOT / "checkpoints" / "hammer-study" / "hammer-v3-cac-s0"
OPTIONAL = {"ray": "sweep", "pybullet": "panda", "panda-gym": "panda", "dagma": "dagma"}


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("dist")
    # Builds write build/ and the egg-info into the tree: pytest-xdist workers (which share the
    # parent of their base temp) take turns, or one reads the other's half-written files.
    with open(tmp_path_factory.getbasetemp().parent / "build-tree.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        # No isolation: the build backend (setuptools) is this environment's, no network.
        subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
                        "-q", "-w", str(out), str(ROOT)], check=True)  # fmt: skip
        subprocess.run([sys.executable, "-m", "build", "--sdist", "--no-isolation", "-o",
                        str(out), str(ROOT)], check=True, capture_output=True)  # fmt: skip
    return {"wheel": next(out.glob("*.whl")), "sdist": next(out.glob("*.tar.gz"))}


@pytest.fixture(scope="module")
def installed(built, tmp_path_factory) -> Path:
    """A fresh venv with the wheel installed; its other imports come from this environment."""
    venv = tmp_path_factory.mktemp("venv") / "env"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    site = next((venv / "lib").glob("python*/site-packages"))
    # The dependencies this environment has: its site-packages as a path entry. Its .pth files
    # (this checkout's editable install among them) are not processed from there.
    (site / "reuse-dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    python = venv / "bin" / "python"
    subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install",
                    "--no-deps", "--no-index", "-q", str(built["wheel"])], check=True)  # fmt: skip
    return venv


def _run(venv: Path, *args: str, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run([str(venv / "bin" / "cac-explain"), *args], capture_output=True,
                          text=True, cwd=venv, **kwargs)  # fmt: skip


def test_the_wheel_carries_the_page_and_light_requirements(built):
    with zipfile.ZipFile(built["wheel"]) as wheel:
        names = wheel.namelist()
        metadata = wheel.read(next(n for n in names if n.endswith("METADATA"))).decode()
    assert {"cac_explain/web/index.html", "cac_explain/web/app.js"} <= set(names)
    assert f"Version: {__version__}" in metadata
    assert "License-Expression: MIT" in metadata and "Classifier:" in metadata
    assert "Description-Content-Type: text/markdown" in metadata
    requirements = re.findall(r"^Requires-Dist: (.+)$", metadata, flags=re.M)
    for name, extra in OPTIONAL.items():
        (line,) = [r for r in requirements if r.startswith(name + "=")]
        assert f'extra == "{extra}"' in line, line  # never pulled by the base install
    assert any(r.startswith("torch") and "extra" not in r for r in requirements)


def test_the_sdist_carries_the_page_and_the_license(built):
    import tarfile

    with tarfile.open(built["sdist"]) as sdist:
        names = {Path(*Path(n).parts[1:]).as_posix() for n in sdist.getnames()}
    # The page comes as the files the symlink points at, so a wheel built from the sdist has it.
    assert {"cac_explain/web/index.html", "LICENSE", "pyproject.toml", "README.md"} <= names


def test_the_installed_tool_reports_and_lists(installed):
    version = _run(installed, "--version")
    assert version.returncode == 0 and version.stdout.strip() == f"cac-explain {__version__}"
    tasks = _run(installed, "tasks", "--json")
    assert tasks.returncode == 0
    assert "metaworld/hammer-v3" in {task["id"] for task in json.loads(tasks.stdout)}
    module = subprocess.run([str(installed / "bin" / "python"), "-m", "cac_explain", "--version"],
                            capture_output=True, text=True, cwd=installed)  # fmt: skip
    assert module.stdout.strip() == f"cac-explain {__version__}"
    # It runs from the wheel, not from this checkout.
    where = subprocess.run([str(installed / "bin" / "python"), "-c",
                            "import cac_explain; print(cac_explain.__file__)"],
                           capture_output=True, text=True, cwd=installed)  # fmt: skip
    assert str(installed) in where.stdout


def test_serve_without_runs_outside_a_clone_says_what_to_pass(installed):
    result = _run(installed, "serve")
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1 and "cac-explain serve RUN_OR_FOLDER" in result.stderr
    assert "Traceback" not in result.stderr


def _assets(page: str, base: str) -> set[str]:
    """Every script, stylesheet and ES module the page loads, following imports."""
    found = set(re.findall(r'(?:src|href)="(/(?:static|vendor)/[^"]+)"', page))
    queue = [path for path in found if path.endswith(".js") and path.startswith("/static/")]
    while queue:
        path = queue.pop()
        source = urllib.request.urlopen(base + path, timeout=10).read().decode()
        for module in re.findall(r'from "\./([^"]+)"', source):
            child = f"/static/{module}"
            if child not in found:
                found.add(child)
                queue.append(child)
    return found


def test_the_installed_wheel_serves_the_dashboard_with_every_asset(installed):
    process = subprocess.Popen([str(installed / "bin" / "cac-explain"), "serve",
                                str(SHIPPED_RUN), "--port", "0"], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True, cwd=installed)  # fmt: skip
    try:
        lines: list[str] = []
        reader = threading.Thread(target=lambda: lines.append(process.stdout.readline()))
        reader.start()
        reader.join(60)
        assert lines and lines[0].startswith("cac-explain serve: http://127.0.0.1:"), lines
        base = lines[0].split()[2].rstrip("/")
        page = urllib.request.urlopen(base + "/", timeout=10)
        assert page.status == 200
        assets = _assets(page.read().decode(), base)
        assert {"/static/app.js", "/static/style.css", "/vendor/plotly.min.js"} <= assets
        assert len(assets) >= 10
        for path in sorted(assets):
            assert urllib.request.urlopen(base + path, timeout=10).status == 200, path
        runs = json.loads(urllib.request.urlopen(base + "/api/runs", timeout=10).read())
        assert [run["id"] for run in runs] == ["hammer-v3-cac-s0"]
    finally:
        process.terminate()
        process.wait(10)


def test_a_missing_extra_is_one_line_and_exit_2(installed):
    """Ray made unimportable, as in a base install: the sweep says which extra it needs."""
    code = ("import sys; sys.modules['ray'] = None; from cac_explain.cli import main; "
            "sys.exit(main(['sweep', '--tasks', 'gym/Pendulum-v1', '--seeds', '1', "
            "'--out', 'sweep']))")  # fmt: skip
    result = subprocess.run([str(installed / "bin" / "python"), "-c", code], capture_output=True,
                            text=True, cwd=installed)  # fmt: skip
    assert result.returncode == 2
    assert result.stderr == (
        "cac-explain sweep: a sweep needs the [sweep] extra: pip install 'cac-explain[sweep]'\n"
    )
