"""Recordings as a user sees them: rerun's own web viewer (`rerun --serve-web`, the installed rerun-sdk's
command) on a merged comparison, in Debian's Chromium. Needs /usr/bin/chromium (CI installs it)."""

import io
import os
import shutil
import time
from pathlib import Path

import numpy as np
import pytest

import opspace_lab as osl
from opspace_lab.record.compare import PALETTE, compare, controller_color
from tests.support import rerun_web

CHROMIUM = "/usr/bin/chromium"
ARTIFACTS = Path(__file__).resolve().parent.parent / "test-artifacts"

if not (shutil.which(CHROMIUM) and __import__("importlib").util.find_spec("playwright")):
    if os.environ.get("OPSPACE_LAB_REQUIRE_BROWSER"):
        raise RuntimeError(f"the viewer tests need {CHROMIUM} and playwright")
    pytest.skip(f"no {CHROMIUM} or playwright here (CI installs both)", allow_module_level=True)


def _colour_pixels(png: bytes, colour, box) -> int:
    """Pixels within a small distance of `colour` inside box (x0, y0, x1, y1) of the screenshot."""
    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    x0, y0, x1, y1 = box
    region = img[y0:y1, x0:x1]
    return int((np.abs(region - np.array(colour)).sum(axis=2) < 60).sum())


W, H = 1600, 900  # the browser window


def _screenshot_until(url: str, shown, timeout_s: float = 240.0, size=(W, H)) -> bytes:
    """Screenshots of rerun's web viewer at `url` in Chromium (a window of `size`), once a second, until
    `shown(png)` holds or the timeout passes (a busy machine renders late); the last one."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=[
            "--no-sandbox", "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
            "--disable-background-networking", "--no-first-run"])
        try:
            page = browser.new_page(viewport={"width": size[0], "height": size[1]})
            page.set_default_timeout(int(1000 * timeout_s))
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
        return rerun_web(spawn, path)
    return open_file


def test_compare_in_rerun_web_viewer_shows_one_distinct_line_per_run(tmp_path, viewer):
    """Three runs of three controllers overlay in one error plot, each line in its controller's colour."""
    runs = [osl.run_experiment("figure8_slow", controller=c, preset=p, duration=4.0, record=tmp_path / f"c{c}.rrd")
            for c, p in ((1, "ideal"), (5, "ideal"), (3, "sarcos"))]
    out = tmp_path / "merged.rrd"
    compare([r.recording for r in runs], out)
    url = viewer(out)
    plot = (int(0.42 * W), 60, W - 20, H - 60)  # the error plot: the right 3/5, its whole height (compare.py)

    def counts(png):
        return [_colour_pixels(png, controller_color(c), plot) for c in (1, 5, 3)]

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


def _legend_dots(png: bytes, box, colours) -> list[tuple[float, float, int]]:
    """The filled dots of one of `colours` inside box (x0, y0, x1, y1), as rerun's legend draws one per line:
    (x, y, colour index), each a round blob 4-14 px across filled over half its box (a line's stretch is long or
    thin)."""
    from PIL import Image

    x0, y0, x1, y1 = box
    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)[y0:y1, x0:x1]
    dots = []
    for k, colour in enumerate(colours):
        mask = np.abs(img - np.array(colour)).sum(axis=2) < 40
        seen = np.zeros_like(mask)
        for start in zip(*np.nonzero(mask)):
            if seen[start]:
                continue
            seen[start], stack, blob = True, [start], []
            while stack:  # the blob's pixels (4-connected)
                y, x = stack.pop()
                blob.append((y, x))
                for n in ((y + 1, x), (y - 1, x), (y, x + 1), (y, x - 1)):
                    if 0 <= n[0] < mask.shape[0] and 0 <= n[1] < mask.shape[1] and mask[n] and not seen[n]:
                        seen[n] = True
                        stack.append(n)
            ys, xs = np.array(blob).T
            h, w = np.ptp(ys) + 1, np.ptp(xs) + 1
            if 4 <= h <= 14 and 4 <= w <= 14 and len(blob) >= 0.5 * h * w:
                dots.append((x0 + xs.mean(), y0 + ys.mean(), k))
    return dots


def _legend_column(dots) -> list[int]:
    """The colour indices of the dots in the legend's column (the x most dots share, within 2 px), top to bottom."""
    if not dots:
        return []
    x = max((d[0] for d in dots), key=lambda c: sum(abs(d[0] - c) <= 2 for d in dots))
    return [k for _, _, k in sorted((d for d in dots if abs(d[0] - x) <= 2), key=lambda d: d[1])]


def test_compare_of_a_seventeen_segment_session_lists_every_segment_in_a_legend_at_1366x768(tmp_path, viewer):
    """compare of a live eight-arm session with nine switches (17 segments) in rerun's web viewer at 1366x768:
    one position-error plot per controller (a grid of two columns, four rows), and every segment's line has its
    dot in its controller's plot's legend on the screen, in that controller's colour."""
    from opspace_lab.live import commands
    from opspace_lab.live.lab import Lab
    from opspace_lab.record.compare import plot_groups
    from opspace_lab.record.reader import read_recording
    from tests.support import Clock, tick

    clock = Clock()
    lab = Lab(osl.load_robot(), "all", recordings=tmp_path / "rec", clock=clock)

    def run(seconds):
        tick(lab, clock, seconds)

    run(1.5)
    lab.post(commands.Push(arm=commands.EVERY_ARM))
    run(1.0)
    for arm, c in [(0, 6), (1, 5), (2, 4), (3, 2), (4, 1), (5, 7), (6, 3), (7, 6), (0, 2)]:
        lab.post(commands.SelectArm(arm))
        lab.post(commands.SetController(c, arm=arm))
        run(0.6)
    lab.stop()
    files = sorted(lab.session.dir.glob("*.rrd"))
    assert len(files) == 17
    settings = [read_recording(f, entities=(), views=False).settings for f in files]
    groups = plot_groups(settings)
    assert sorted(i for g in groups for i in g) == list(range(17)) and len(groups) == 8
    assert all(len({settings[i]["controller"] for i in g}) == 1 for g in groups)
    out = tmp_path / "m.rrd"
    compare([lab.session.dir], out)
    url = viewer(out)
    w, h = 1366, 768
    x0, y0, y1 = int(0.4 * w), 40, h - 30  # the error plots' grid: the right 3/5, the window's height
    dx, dy = (w - x0) // 2, (y1 - y0) // 4
    cells = [(x0 + c * dx, y0 + r * dy, x0 + (c + 1) * dx, y0 + (r + 1) * dy) for r in range(4) for c in range(2)]

    def listed(png):
        return [_legend_column(_legend_dots(png, box, PALETTE)) for box in cells]

    # each controller's plot lists its runs, each dot in the controller's colour
    want = [[PALETTE.index(controller_color(settings[g[0]]["controller"]))] * len(g) for g in groups]
    png = _screenshot_until(url, lambda png: listed(png) == want, size=(w, h))
    ARTIFACTS.mkdir(exist_ok=True)
    (ARTIFACTS / "compare_17_segments_1366x768.png").write_bytes(png)
    assert listed(png) == want, f"legend dots (colour indices) per plot: {listed(png)}, every segment's: {want}"
