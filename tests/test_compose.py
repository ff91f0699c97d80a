"""`docker compose up` for real, the dashboard's web viewer in a real browser (issue 16), and
``cell paper``'s report.html in the same browser.

Run by ``make compose-test``: it prepares a Docker engine, Compose v2, the base image and a
headless browser (``scripts/compose-engine.sh``), then runs these with ``CELL_COMPOSE=engine``.
Where no engine can start it runs ``tests/test_deploy.py``'s local-process emulation instead
(``CELL_COMPOSE=emulate``) and says so. ``make test`` skips them. Figures (build time, image
size, time to healthy), the services' logs and the screenshots go to ``build/compose-test/``.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from compliant_cell.services.compose import IMAGE

from procs import CELL, Proc, free_port, process_cell

pytestmark = pytest.mark.compose

ROOT = Path(__file__).resolve().parents[1]
COMPOSE_FILE = ROOT / "docker-compose.yml"
ARTEFACTS = ROOT / "build" / "compose-test"
MODE = os.environ.get("CELL_COMPOSE", "")
SERVED = ("router", "sim", "master", "slave", "learner", "dashboard")  # with health checks


def _run(argv: list[str], timeout: float, env: dict | None = None,
         check: bool = True) -> subprocess.CompletedProcess:
    out = subprocess.run(argv, capture_output=True, text=True, timeout=timeout,
                         env={**os.environ, **(env or {})})
    if check:
        assert out.returncode == 0, f"{' '.join(argv)}:\n{out.stdout[-3000:]}{out.stderr[-3000:]}"
    return out


def _figure(name: str, value, unit: str) -> None:
    """Keep a measured figure in build/compose-test/figures.json and show it."""
    ARTEFACTS.mkdir(parents=True, exist_ok=True)
    path = ARTEFACTS / "figures.json"
    figures = json.loads(path.read_text()) if path.exists() else {}
    figures[name] = {"value": value, "unit": unit}
    path.write_text(json.dumps(figures, indent=1) + "\n")
    print(f"[compose-test] {name}: {value} {unit}", flush=True)


def _wait(what: str, timeout: float, probe, every: float = 2.0):
    """``probe()`` until it returns something true (then that), or fail after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while True:
        got = probe()
        if got:
            return got
        assert time.monotonic() < deadline, f"{what}: not within {timeout} s"
        time.sleep(every)  # a poll of docker's state, not a wait for an event of ours


class Compose:
    """``docker compose`` on the committed file under a project name of its own."""

    def __init__(self, project: str, env: dict[str, str]):
        self.project, self.env = project, env
        self.base = ["docker", "compose", "-f", str(COMPOSE_FILE), "-p", project]

    def __call__(self, *args: str, timeout: float = 300, check: bool = True):
        return _run(self.base + list(args), timeout, self.env, check)

    def states(self) -> dict[str, dict]:
        out = self("ps", "-a", "--format", "json", timeout=60).stdout
        rows = [json.loads(line) for line in out.splitlines() if line.strip()]
        if len(rows) == 1 and isinstance(rows[0], list):  # older compose: one JSON array
            rows = rows[0]
        return {r["Service"]: r for r in rows}

    def logs(self, service: str) -> str:
        return self("logs", "--no-color", service, timeout=60).stdout

    def leftovers(self) -> list[str]:
        label = f"label=com.docker.compose.project={self.project}"
        ps = _run(["docker", "ps", "-aq", "--filter", label], 60).stdout.split()
        vols = _run(["docker", "volume", "ls", "-q", "--filter", label], 60).stdout.split()
        nets = _run(["docker", "network", "ls", "-q", "--filter", label], 60).stdout.split()
        return ps + vols + nets


@pytest.mark.skipif(MODE != "engine", reason="needs a Docker engine: make compose-test")
def test_docker_compose_up_runs_the_cell_and_e_succeeds_at_8_degrees(tmp_path):
    """The image built, the cell up in containers, every health check, the teleoperation and
    the learner, E at 8 deg from a container on the compose network, watched in a headless
    browser through ``cell dashboard --serve-web`` on the host, the recording and the
    demonstration in the volume, and nothing left after ``down -v``."""
    t0 = time.monotonic()
    _run(["docker", "build", "--network", "host", "-t", IMAGE, str(ROOT)], timeout=1800)
    _figure("image build", round(time.monotonic() - t0, 1), "s")
    size = int(_run(["docker", "image", "inspect", "-f", "{{.Size}}", IMAGE], 60).stdout)
    _figure("image size", round(size / 1e6), "MB")
    # the final image has no build tools, no pip, no caches
    look = _run(["docker", "run", "--rm", "--entrypoint", "sh", IMAGE, "-c",
                 "command -v gcc cc make; ls /root/.cache 2>/dev/null; "
                 "/opt/venv/bin/python -m pip --version 2>/dev/null; "
                 "find /opt/venv -name tests -path '*site-packages*' | head -3; true"], 120)
    assert look.stdout.strip() == "", f"left in the image: {look.stdout}"

    project = f"cctest{os.getpid()}"
    port = free_port()
    compose = Compose(project, {"CELL_ROUTER_PORT": str(port), "CELL_ID": "default"})
    try:
        t1 = time.monotonic()
        compose("up", "-d", "--no-build", timeout=900)  # returns once teleop has started

        def healthy():
            states = compose.states()
            for name in SERVED:  # a service that died is not waited for
                s = states.get(name, {})
                assert s.get("State") in ("running", "restarting", "created"), (
                    f"{name}: {s}\n{compose.logs(name)[-3000:]}")
            return all(states[name].get("Health") == "healthy" for name in SERVED)

        _wait("every service healthy", 600, healthy)
        _figure("up -d to every service healthy", round(time.monotonic() - t1, 1), "s")

        def teleop_done():
            s = compose.states()["teleop"]
            return s if s["State"] == "exited" else None

        teleop = _wait("the teleoperation's demonstration", 900, teleop_done, every=5)
        _figure("up -d to the demonstration recorded", round(time.monotonic() - t1, 1), "s")
        log = compose.logs("teleop")
        assert teleop["ExitCode"] == 0, log[-3000:]
        assert "success" in log, log[-3000:]
        _wait("the learner's push", 300, lambda: "pushed" in compose.logs("learner"))

        # the web viewer of the compose cell, from the host through the router's port, with
        # the dashboard's credentials from the volume (the router wrote them there)
        keys = tmp_path / "keys"
        compose("cp", "router:/data/keys", str(keys), timeout=300)
        web = _web_dashboard(["--cell-id", "default", "--connect", f"tcp/127.0.0.1:{port}",
                              "--mode", "client", "--listen", "", "--keys", str(keys)])
        try:
            url = _viewer_address(web)
            # E at 8 deg from a container on the compose network, on the learned parameters
            t2 = time.monotonic()
            out = compose("run", "--rm", "--no-deps", "-T", "teleop", "run", "--join",
                          "--config", "E", "--angle", "8", "--json", timeout=1200)
            _figure("cell run --join --config E --angle 8", round(time.monotonic() - t2, 1),
                    "s")
            result = json.loads(out.stdout.strip().splitlines()[-1])
            assert result["outcome"] == "success", result["reason"]
            _check_web_viewer(url)  # that episode, in headless chromium
        finally:
            web.stop(timeout=60)

        # the dashboard closes its recording on SIGTERM; then the volume holds both files
        compose("stop", "dashboard", timeout=120)
        sizes = {}
        for name in ("cell.rrd", "demo.arrows"):  # out of the volume, by a stopped container
            compose("cp", f"dashboard:/data/{name}", str(tmp_path / name), timeout=300)
            sizes[name] = (tmp_path / name).stat().st_size
        assert sizes["demo.arrows"] > 100_000 and sizes["cell.rrd"] > 100_000, sizes
        _run([str(Path(sys.executable).parent / "rerun"), "rrd", "verify",
              str(tmp_path / "cell.rrd")], 300)  # a whole recording, footer and all
        _figure("volume: cell.rrd", round(sizes["cell.rrd"] / 1e6, 1), "MB")
        _figure("volume: demo.arrows", round(sizes["demo.arrows"] / 1e6, 1), "MB")
    finally:  # every service's output kept beside the figures
        logs = compose("logs", "--no-color", "--timestamps", timeout=120, check=False)
        ARTEFACTS.mkdir(parents=True, exist_ok=True)
        (ARTEFACTS / "compose-logs.txt").write_text(logs.stdout + logs.stderr)
        t3 = time.monotonic()
        down = compose("down", "-v", "--remove-orphans", "--timeout", "30", timeout=300,
                       check=False)
        _figure("down -v", round(time.monotonic() - t3, 1), "s")
    assert down.returncode == 0, down.stderr[-3000:]
    assert compose.leftovers() == []  # no container, volume or network of the project left


# --- the web viewer -----------------------------------------------------------------------

def _browser() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        if shutil.which(name):
            return shutil.which(name)
    return None


#: Where the blueprint's panels are on a 1600 x 900 page (fractions of width and height): the
#: viewer's left (sources, blueprint) and right (selection) panels open, the 3-D view and the
#: plots above, the events and parameters logs below.
VIEWPORT = {"width": 1600, "height": 900}
REGIONS = {"cell": ((0.13, 0.53), (0.06, 0.77)), "plots": ((0.54, 0.81), (0.06, 0.77)),
           "events": ((0.13, 0.46), (0.82, 0.96)), "parameters": ((0.47, 0.81), (0.82, 0.96))}


def _pixels(png: Path) -> np.ndarray:
    return np.asarray(Image.open(png).convert("RGB")).astype(int)


def _regions(img: np.ndarray) -> dict[str, float]:
    """What the checks look at, by panel: in the 3-D view the fraction of the arms' shaded grey
    (not the white background, not the thin grid) and the pixels of the orange peg and the
    blue hole; in the plots the fraction of coloured line pixels; in the logs the fraction of
    dark text pixels below the table's header row."""
    h, w, _ = img.shape

    def cut(name):
        (x0, x1), (y0, y1) = REGIONS[name]
        return img[int(y0 * h):int(y1 * h), int(x0 * w):int(x1 * w)]

    def spread(a):
        return a.max(axis=2) - a.min(axis=2)

    cell = cut("cell")
    r, g, b = cell[..., 0], cell[..., 1], cell[..., 2]
    grey = (cell.min(axis=2) > 120) & (cell.max(axis=2) < 232) & (spread(cell) < 20)
    orange = (r > 150) & (r - b > 90) & (g > 60) & (g < r - 30)
    blue = (b > 110) & (b - r > 50)
    plots = cut("plots")
    out = {"arms grey": float(grey.mean()), "peg px": int(orange.sum()),
           "hole px": int(blue.sum()), "plot lines": float((spread(plots) > 80).mean())}
    for name in ("events", "parameters"):
        rows = cut(name)[int(0.35 * cut(name).shape[0]):]  # below the header row
        out[f"{name} text"] = float((rows.max(axis=2) < 120).mean())
    return out


def _shows_the_cell(seen: dict) -> bool:
    return (seen["arms grey"] > 0.03 and seen["peg px"] > 30 and seen["hole px"] > 30
            and seen["plot lines"] > 0.002 and seen["events text"] > 0.002)


def _web_dashboard(bus: list[str]) -> Proc:
    """``cell dashboard --serve-web`` on free ports, on the cell that ``bus`` reaches."""
    web, grpc = free_port(), free_port()
    return Proc(CELL + ["dashboard", "--serve-web", "--web-port", str(web), "--grpc-port",
                        str(grpc), *bus], "web-dashboard")


def _viewer_address(dashboard: Proc) -> str:
    url = dashboard.expect("web viewer at", timeout=120).split(" at ", 1)[1].strip()
    dashboard.expect("recording cell", timeout=120)  # subscribed: it sees what comes next
    return url + "&renderer=webgl"  # WebGPU has no software path in headless chromium


def _check_web_viewer(url: str) -> None:
    """Open ``url`` in headless chromium until the cell is drawn; keep the screenshot."""
    from playwright.sync_api import sync_playwright

    browser_bin = _browser()
    assert browser_bin, "no chromium: scripts/compose-engine.sh start installs Debian's"
    ARTEFACTS.mkdir(parents=True, exist_ok=True)
    shot = ARTEFACTS / "web-viewer.png"
    t0 = time.monotonic()
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=browser_bin, headless=True,
                                     args=["--no-sandbox", "--enable-unsafe-swiftshader",
                                           "--use-angle=swiftshader"])
        try:
            page = browser.new_page(viewport=VIEWPORT)
            page.goto(url, wait_until="load", timeout=120_000)
            shots = []

            def loaded():  # the recording streamed in and drawn: two shots alike
                page.screenshot(path=str(shot))
                shots.append(_pixels(shot))
                seen = _regions(shots[-1])
                settled = len(shots) > 1 and np.abs(shots[-1] - shots[-2]).mean() < 0.5
                return seen if settled and _shows_the_cell(seen) else None

            _wait("the web viewer showing the cell (arms, peg, hole, plots, events)", 600,
                  loaded, every=5)
        finally:
            browser.close()
    seen = _regions(_pixels(shot))
    _figure("web viewer: page load to the cell drawn", round(time.monotonic() - t0, 1), "s")
    (ARTEFACTS / "web-viewer-regions.json").write_text(json.dumps(seen, indent=1))
    assert _shows_the_cell(seen), seen
    assert seen["parameters text"] > 0.002, seen  # E's parameters pushed and acknowledged


@pytest.mark.skipif(MODE != "emulate",
                    reason="with an engine the compose test checks the compose cell's viewer")
def test_the_dashboards_web_viewer_shows_the_cell_in_a_browser():
    """Without an engine: the same check on a cell of local processes."""
    with process_cell("webview") as c:
        bus = c.joins
        c.procs["dashboard"] = dashboard = _web_dashboard(bus)
        url = _viewer_address(dashboard)
        run = Proc(CELL + ["run", "--join", "--config", "E", "--angle", "8", "--json", *bus],
                   "run")
        assert run.p.wait(900) == 0, run.text()[-3000:]
        assert json.loads(run.output[-1])["outcome"] == "success"
        _check_web_viewer(url)


# --- the report of cell paper -----------------------------------------------------------------

def check_report_page(report: Path, shot: Path) -> dict:
    """Open ``report`` (``cell paper``'s report.html, from its file) in headless chromium and
    keep a screenshot of the whole page at ``shot``; return what rendered: per table its id and
    body rows and height, per image its name and decoded width, and every request the page
    made for something other than itself and its data URIs (none: it is self-contained)."""
    from playwright.sync_api import sync_playwright

    browser_bin = _browser()
    assert browser_bin, "no chromium: scripts/compose-engine.sh start installs Debian's"
    shot.parent.mkdir(parents=True, exist_ok=True)
    url = report.resolve().as_uri()
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=browser_bin, headless=True,
                                     args=["--no-sandbox"])
        try:
            page = browser.new_page(viewport={"width": 1280, "height": 900})
            fetched: list[str] = []
            page.on("request", lambda r: fetched.append(r.url)
                    if r.url != url and not r.url.startswith("data:") else None)
            page.goto(url, wait_until="load", timeout=60_000)
            page.wait_for_function("[...document.images].every(i => i.complete)",
                                   timeout=60_000)
            seen = page.evaluate("""() => ({
                tables: [...document.querySelectorAll('table')].map(t => ({
                    id: t.id, rows: t.tBodies.length ? t.tBodies[0].rows.length : 0,
                    height: t.getBoundingClientRect().height})),
                images: [...document.images].map(i => ({
                    alt: i.alt, width: i.naturalWidth,
                    shown: i.getBoundingClientRect().width}))})""")
            page.screenshot(path=str(shot), full_page=True)
        finally:
            browser.close()
    return {**seen, "fetched": fetched}


@pytest.mark.skipif(not MODE, reason="make compose-test: needs its headless browser")
def test_the_report_of_cell_paper_renders_in_a_browser(tmp_path):
    """``cell paper --quick``'s report.html in headless chromium: every table has rows and takes
    room on the page, every figure decodes and is shown, nothing is fetched; the screenshot is
    kept in build/compose-test/report.png."""
    out = tmp_path / "results"
    _run(CELL + ["paper", "--quick", "--gains", "cell", "--out", str(out), "--jobs", "2"],
         timeout=1500)
    seen = check_report_page(out / "report.html", ARTEFACTS / "report.png")
    (ARTEFACTS / "report-rendered.json").write_text(json.dumps(seen, indent=1))
    ids = [t["id"] for t in seen["tables"]]
    assert {"configurations-table", "table-i-values", "table-i-orderings", "table-ii-values",
            "table-ii-orderings", "friction-table", "analysis-table", "recordings-table",
            "settings-table"} <= set(ids)
    assert all(t["rows"] > 0 and t["height"] > 0 for t in seen["tables"]), seen["tables"]
    assert len(seen["images"]) == 3, seen["images"]
    assert all(i["width"] > 0 and i["shown"] > 0 for i in seen["images"]), seen["images"]
    assert seen["fetched"] == []
    assert _pixels(ARTEFACTS / "report.png").shape[0] > 900  # the whole page, not the window
