"""What the page tests in Chromium share (tests/test_classroom_browser.py, test_colours_browser.py): the
browser's flags and waits, the panel's geometry, and the measures of a page's pixels, plots and controls."""

import asyncio
import io
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from opspace_lab.record.palette import CONTROLLERS
from opspace_lab.server import layout
from opspace_lab.server.panel import SOFTWARE_NOTE
from opspace_lab.server.plots import number

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
        "--disable-sync", "--no-first-run", "--enable-unsafe-swiftshader"]
TIMEOUT_MS = 300_000
WAIT_S = 300.0  # [s] the most any condition is waited for (a machine under a load of 10-15 renders slowly)
ARTIFACTS = Path(__file__).resolve().parent.parent / "test-artifacts"
PANEL_LEFT = {1366: 966, 1920: 1520}  # [px] where the GUI panel begins (measured: its card's left edge)

if not (shutil.which(CHROMIUM) and __import__("importlib").util.find_spec("playwright")):
    if os.environ.get("OPSPACE_LAB_REQUIRE_BROWSER"):
        raise RuntimeError(f"the browser tests need {CHROMIUM} and playwright")
    pytest.skip(f"no {CHROMIUM} or playwright here (CI installs both)", allow_module_level=True)


def _project(camera, points, width: int, height: int) -> np.ndarray:
    """World points (K, 3) -> their pixels (K, 2) through the browser's camera (viser: OpenCV convention, +z looking,
    -y up; vertical field of view)."""
    import mujoco

    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, np.asarray(camera.wxyz, float))
    p = (np.asarray(points, float) - np.asarray(camera.position, float)) @ R.reshape(3, 3)
    f = 0.5 * height / np.tan(0.5 * camera.fov)
    return np.column_stack([width / 2 + f * p[:, 0] / p[:, 2], height / 2 + f * p[:, 1] / p[:, 2]])


def _near(img: np.ndarray, colour, box, tol: int = 40) -> int:
    """Pixels within `tol` (summed over RGB) of `colour` inside box (x0, y0, x1, y1)."""
    x0, y0, x1, y1 = (int(round(v)) for v in box)
    region = img[max(0, y0):max(0, y1), max(0, x0):max(0, x1)].astype(int)
    return int((np.abs(region - np.array(colour)).sum(axis=2) < tol).sum())


def _hued(img: np.ndarray, colour, box) -> int:
    """Pixels inside box of `colour`'s hue, however lit: their chroma (colour less its grey) points the way the
    colour's does (cosine above 0.95) and is not faint (over 12 of 255)."""
    x0, y0, x1, y1 = (int(round(v)) for v in box)
    region = img[max(0, y0):max(0, y1), max(0, x0):max(0, x1)].astype(float).reshape(-1, 3)
    chroma = region - region.mean(axis=1, keepdims=True)
    c = np.asarray(colour, float) - np.mean(colour)
    size = np.linalg.norm(chroma, axis=1)
    cos = chroma @ c / np.maximum(size * np.linalg.norm(c), 1e-9)
    return int(((size > 12) & (cos > 0.95)).sum())


def _palette_counts(img: np.ndarray, box, tol: float = 25.0) -> dict:
    """Per controller, the coloured pixels inside box (max - min channel over 40: not the white card, the grey
    pedestals or the sky) nearest its colour's blend with white (the segment from the colour to white, within `tol`
    in RGB): a card's text and border, drawn in its colour and blended with white at their edges as the picture is
    filtered, count for their own controller (orange and brown share a hue, not a segment)."""
    x0, y0, x1, y1 = (int(round(v)) for v in box)
    px = img[max(0, y0):max(0, y1), max(0, x0):max(0, x1)].astype(float).reshape(-1, 3)
    px = px[px.max(axis=1) - px.min(axis=1) > 40]
    dist = []
    for c in CONTROLLERS.values():
        c = np.asarray(c, float)
        v = 255.0 - c
        t = np.clip((px - c) @ v / (v @ v), 0.0, 1.0)
        dist.append(np.linalg.norm(px - (c + t[:, None] * v), axis=1))
    d = np.array(dist).reshape(len(CONTROLLERS), -1)
    best, near = d.argmin(axis=0), d.min(axis=0) < tol
    return {k: int(((best == i) & near).sum()) for i, k in enumerate(CONTROLLERS)}


# What each live plot draws, read from viser's client through its E2E testpoint (window.__viserTestpoints, which the
# client registers for tests: each chart and its data arrays): [(title, [t, line 1, line 2, ...]), ...]
DRAWN = ("() => Object.values((window.__viserTestpoints || {}).uplots || {}).filter(p => p.chart.root.isConnected)"
         ".map(p => [p.chart.root.querySelector('.u-title').textContent, p.chart.data.map(a => Array.from(a)), "
         "[p.chart.scales.x.min, p.chart.scales.x.max]])")


def _boxes(lab, app, camera, size):
    """Per arm: its drawn box (pedestal foot to shoulder, layout.ARM_X wide, from the bases' plane to the hands',
    0.45 m nearer the camera) and its label card's, in pixels."""
    arms, labels = [], []
    for i, scene in enumerate(app.scenes):
        o = scene.offset
        corners = [o + (x, y, z) for x in layout.ARM_X for y in (0.0, 0.45) for z in layout.ARM_Z]  # to the hand
        arms.append(_project(camera, corners, *size))
        w, h = scene.label.size
        card = [o + (layout.LABEL_X + dx, layout.MID_Y, layout.LABEL_Z + dz) for dx in (-w / 2, w / 2) for dz in (0.0, h)]
        labels.append(_project(camera, card, *size))
    box = lambda p: (p[:, 0].min(), p[:, 1].min(), p[:, 0].max(), p[:, 1].max())  # noqa: E731
    return [box(p) for p in arms], [box(p) for p in labels]



async def _poll(page, cond, timeout_s: float = WAIT_S):
    """What the page's plots draw (DRAWN), read every 0.25 s until cond(drawn) holds: (held, the last reading)."""
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout_s
    while True:
        drawn = await page.evaluate(DRAWN)
        if cond(drawn) or loop.time() > deadline:
            return cond(drawn), drawn
        await page.wait_for_timeout(250)


async def _still(page, box, timeout_s: float = WAIT_S):
    """Screenshots until two in a row agree inside box (x0, y0, x1, y1), all but 0.2 % of its pixels within 8 of 255
    (software WebGL's rasteriser is not bit-exact from frame to frame): the paused scene, drawn. (held, png)"""
    from PIL import Image

    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout_s
    crop = lambda png: np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))[box[1]:box[3], box[0]:box[2]]  # noqa: E731
    last = await page.screenshot()
    while loop.time() < deadline:
        png = await page.screenshot()
        if (np.abs(crop(png).astype(int) - crop(last)).max(axis=2) > 8).mean() < 0.002:
            return True, png
        last = png
    return False, last


async def _software_note(page):
    """The box of viser's software-WebGL note on a page (headless Chromium renders in software, so viser shows it as
    the page mounts, before its panel: it is there once the panel is), or None; left open, as a lecturer's laptop
    without a GPU shows it (panel.PANEL_CSS moves it off the labels)."""
    note = page.locator(f"#{SOFTWARE_NOTE}")
    return await note.first.bounding_box() if await note.count() else None


# Each shown plot's title, its y axis's tick labels as uPlot drew them and its y scale's top (viser's testpoint)
TICKS = ("() => Object.values((window.__viserTestpoints || {}).uplots || {}).filter(p => p.chart.root.isConnected)"
         ".map(p => [p.chart.root.querySelector('.u-title').textContent, p.chart.axes[1]._values, "
         "p.chart.scales.y.max, p.chart.axes[1].label])")


def check_ticks(ticks) -> None:
    """The shown plots' y axes as uPlot drew them (TICKS): the hand's and the elbow's, each numbered from "0", its
    range at least the plot's span (plots.PLOTS: 1 mm, 5 mm), its highest number at least the span and half its
    top, its ticks labelled with the plot's unit."""
    from opspace_lab.server.plots import PLOTS

    assert sorted(title.split()[0] for title, *_ in ticks) == ["elbow", "hand"], ticks
    for title, values, top, label in ticks:
        _, _, _, unit, span = next(p for p in PLOTS if p[0] == title)
        assert values and float(values[0]) == 0 and all(float(v.replace(",", "")) >= 0 for v in values), values
        highest = float(values[-1].replace(",", ""))
        assert top >= span and highest >= span and highest >= top / 2 and label == unit, (title, values, top, label)


READOUT = "() => (document.querySelector('.opspace-readout') || {}).textContent || ''"


async def _readout(page, peaks) -> str:
    """The readout's text under the plots once it reads every arm's peaks [(controller, scoring.PushPeaks)] as
    the page formats them (plots.number, in mm), waited for (asserted within WAIT_S)."""
    want = [f"{number(1000 * p.hand)} / {number(1000 * p.elbow)}" for _, p in peaks]
    loop = asyncio.get_running_loop()
    deadline = loop.time() + WAIT_S
    text = await page.evaluate(READOUT)
    while not all(w in text for w in want):
        assert loop.time() < deadline, (text, want)
        await page.wait_for_timeout(250)
        text = await page.evaluate(READOUT)
    return text


async def _controls(page, kp: str) -> dict:
    """The boxes of the demo's controls on a page (None: not shown)."""
    boxes = {}
    for name in ("Controller", "Task", "Preset"):
        boxes[name] = await page.get_by_label(name, exact=True).bounding_box()
    for name in (kp, "Kd [1/s]"):
        boxes[name] = await page.get_by_text(name, exact=True).bounding_box()
    for name in ("Realistic preset: sarcos", PUSH):
        boxes[name] = await page.get_by_role("button", name=name).bounding_box()
    return boxes


async def _plots(page) -> list:
    shown = page.locator(".uplot")  # the orientation plot is not in the page on a position task
    return [await shown.nth(i).bounding_box() for i in range(await shown.count())]


PUSH = "Push the elbow (10 N, 0.5 s)"
