"""Recordings as a user sees them: rerun's own web viewer (`rerun --serve-web`, the installed rerun-sdk's
command) on a merged comparison, in Debian's Chromium. Needs /usr/bin/chromium (CI installs it)."""

import io
import os
import shutil
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

import opspace_lab as osl
from opspace_lab.record.compare import PALETTE, compare

CHROMIUM = "/usr/bin/chromium"
RERUN = Path(sys.executable).with_name("rerun")
ARTIFACTS = Path(__file__).resolve().parent.parent / "test-artifacts"

if not (shutil.which(CHROMIUM) and __import__("importlib").util.find_spec("playwright")):
    if os.environ.get("OPSPACE_LAB_REQUIRE_BROWSER"):
        raise RuntimeError(f"the viewer tests need {CHROMIUM} and playwright")
    pytest.skip(f"no {CHROMIUM} or playwright here (CI installs both)", allow_module_level=True)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _colour_pixels(png: bytes, colour, box) -> int:
    """Pixels within a small distance of `colour` inside box (x0, y0, x1, y1) of the screenshot."""
    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    x0, y0, x1, y1 = box
    region = img[y0:y1, x0:x1]
    return int((np.abs(region - np.array(colour)).sum(axis=2) < 60).sum())


W, H = 1600, 900  # the browser window


def _screenshot_until(url: str, shown, timeout_s: float = 240.0) -> bytes:
    """Screenshots of rerun's web viewer at `url` in Chromium, once a second, until `shown(png)` holds or the
    timeout passes (a busy machine renders late); the last one."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=[
            "--no-sandbox", "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
            "--disable-background-networking", "--no-first-run"])
        try:
            page = browser.new_page(viewport={"width": W, "height": H})
            page.goto(url)
            deadline = time.monotonic() + timeout_s
            while True:
                png = page.screenshot()
                if shown(png) or time.monotonic() > deadline:
                    return png
                page.wait_for_timeout(1000)
        finally:
            browser.close()


@pytest.fixture
def viewer(spawn):
    """rerun's web viewer serving one file: (open(file) -> url)."""
    def open_file(path):
        web, grpc = _free_port(), _free_port()
        proc = spawn([str(RERUN), "--serve-web", "--bind", "127.0.0.1", "--web-viewer-port", str(web), "--port",
                      str(grpc), str(path)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        deadline = time.monotonic() + 120
        while True:
            try:
                urllib.request.urlopen(f"http://127.0.0.1:{web}", timeout=2)
                break
            except OSError:
                assert proc.poll() is None and time.monotonic() < deadline, "rerun --serve-web did not start"
                time.sleep(0.2)
        return f"http://127.0.0.1:{web}/?url=rerun%2Bhttp://127.0.0.1:{grpc}/proxy"
    return open_file


def test_compare_in_rerun_web_viewer_shows_one_distinct_line_per_run(tmp_path, viewer):
    runs = [osl.run_experiment("figure8_slow", controller=c, preset=p, duration=4.0, record=tmp_path / f"c{c}.rrd")
            for c, p in ((1, "ideal"), (5, "ideal"), (3, "sarcos"))]
    out = tmp_path / "merged.rrd"
    compare([r.recording for r in runs], out)
    url = viewer(out)
    plot = (int(0.42 * W), 60, W - 20, int(0.7 * H))  # the error plot: the right 3/5 above the runs table

    def counts(png):
        return [_colour_pixels(png, PALETTE[i], plot) for i in range(len(runs))]

    png = _screenshot_until(url, lambda png: min(counts(png)) > 400)  # every run's colour draws a line
    counts = counts(png)
    ARTIFACTS.mkdir(exist_ok=True)
    (ARTIFACTS / "compare_in_rerun_viewer.png").write_bytes(png)
    assert min(counts) > 400, f"pixels of each run's colour in the error plot: {counts}"


def test_a_single_run_opens_with_the_arm_and_its_trace_in_view(tmp_path, viewer):
    """The default blueprint's camera frames the arm and the task: the hand's trace (its colour) is drawn in the
    3D view, and the pedestal (dark grey) does not fill it."""
    from opspace_lab.record.writer import TRACE_COLOR

    res = osl.run_experiment("figure8_slow", controller=5, duration=4.0, record=tmp_path / "one.rrd")
    url = viewer(res.recording)
    view = (10, 60, int(0.58 * W), int(0.75 * H))  # the 3D view: the left 3/5, above the events
    png = _screenshot_until(url, lambda png: _colour_pixels(png, TRACE_COLOR, view) > 150)
    trace = _colour_pixels(png, TRACE_COLOR, view)
    ARTIFACTS.mkdir(exist_ok=True)
    (ARTIFACTS / "single_run_in_rerun_viewer.png").write_bytes(png)
    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    x0, y0, x1, y1 = view
    dark = (img[y0:y1, x0:x1].sum(axis=2) < 3 * 90).mean()
    assert trace > 150, f"trace pixels in the 3D view: {trace}"
    assert dark < 0.3, f"{100 * dark:.0f} % of the 3D view is dark: the pedestal fills it"
