"""The lab in a real browser (Debian's Chromium through playwright): it renders the arm and its GUI drives the
server. Needs /usr/bin/chromium; CI installs it and sets OPSPACE_LAB_REQUIRE_BROWSER=1, so there it cannot skip."""

import asyncio
import io
import os
import shutil
import socket
from pathlib import Path

import numpy as np
import pytest

from opspace_lab.live import commands
from opspace_lab.server.pointer import N_PER_PX
from tests.support import until

pytestmark = pytest.mark.browser  # run alone, after the rest (pyproject.toml: markers)

ARTIFACTS = Path(__file__).resolve().parent.parent / "test-artifacts"
CHROMIUM = "/usr/bin/chromium"
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
        "--disable-sync", "--no-first-run", "--enable-unsafe-swiftshader"]

if not (shutil.which(CHROMIUM) and __import__("importlib").util.find_spec("playwright")):
    if os.environ.get("OPSPACE_LAB_REQUIRE_BROWSER"):
        raise RuntimeError(f"the browser tests need {CHROMIUM} and playwright")
    pytest.skip(f"no {CHROMIUM} or playwright here (CI installs both)", allow_module_level=True)


TIMEOUT_MS = 180_000  # playwright's per-action limit: generous, a busy machine renders late


def _drawn(png: bytes) -> bool:
    """Something is drawn on a canvas screenshot: more than 2 % of its pixels differ from its background."""
    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    background = np.median(img.reshape(-1, 3), axis=0)
    return (np.abs(img - background).sum(axis=2) > 40).mean() > 0.02


# The hover outline's yellow pixels more than with the pointer away: 233-274 px more in some paused poses (the
# forearm seen end-on: the bound was 300, and the test failed 1 run in 5 waiting 60 s for them), 300-700 in others
OUTLINE_PX = 150


def _outlined(over: bytes, away: bytes) -> bool:
    """Whether the picture with the pointer over the link shows its outline: OUTLINE_PX more yellow pixels than the
    picture with the pointer away, and at least twice as many."""
    n_over, n_away = _outline_pixels(over), _outline_pixels(away)
    return n_over > max(2 * n_away, n_away + OUTLINE_PX)


def _legends_at(legend, t: float) -> bool:
    """Whether every plot legend (its values' texts, t first) reads sim time t, as the page rounds it."""
    try:
        return bool(legend) and all(abs(float(values[0].replace(",", "")) - t) <= 2e-3 for values in legend)
    except (ValueError, IndexError):  # "--" or no values yet
        return False


async def _until_drawn(page, timeout_s: float = 180.0) -> bytes:
    """The first canvas's screenshot, once it shows a drawing (polled; never a fixed wait)."""
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout_s
    canvas = page.locator("canvas").first
    await canvas.wait_for(state="visible")
    while True:
        png = await canvas.screenshot()
        if _drawn(png) or loop.time() > deadline:
            return png
        await page.wait_for_timeout(250)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_page_renders_the_arm_and_its_dropdown_drives_the_server(tmp_path):
    from PIL import Image
    from playwright.async_api import async_playwright

    from opspace_lab.server import serve, shutdown

    app, lab, server = serve("127.0.0.1", _free_port(), recordings=tmp_path, block=False)
    url = f"http://127.0.0.1:{server.get_port()}"

    async def session():
        async with async_playwright() as p:
            browser = await p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
            page = await browser.new_page(viewport={"width": 1400, "height": 850})
            page.set_default_timeout(TIMEOUT_MS)
            errors = []
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append(str(e)))
            await page.goto(url)
            canvas = await _until_drawn(page)
            shot = await page.screenshot()
            dropdown = page.get_by_label("Controller", exact=True)
            shown = await dropdown.input_value()
            await dropdown.click()
            await page.get_by_role("option", name="6: gauss").click()
            await until(lambda: lab.arm.settings.controller == 6)
            await browser.close()
            return errors, shot, canvas, shown

    try:
        errors, shot, canvas, shown = asyncio.run(session())
        controller_after = lab.arm.settings.controller
        events = [text for _, text in lab.arm.events]
    finally:
        shutdown(app, lab, server)
    ARTIFACTS.mkdir(exist_ok=True)
    (ARTIFACTS / "lab.png").write_bytes(shot)
    assert errors == []
    img = np.asarray(Image.open(io.BytesIO(canvas)).convert("RGB")).astype(int)
    assert _drawn(canvas)  # the arm, the pedestal and the grid are drawn, not a blank canvas
    assert len(np.unique(img.reshape(-1, 3)[::7], axis=0)) > 50
    assert shown == "5: simplified_accel"
    assert controller_after == 6 and any(e.startswith("controller -> 6") for e in events)


def test_an_exported_scene_plays_from_disk():
    """Opened as a file, with no server, the exported page draws the arm on its canvas."""
    from playwright.async_api import async_playwright

    page_path = Path(__file__).resolve().parent.parent / "static_scenes" / "figure8_slow_c5.html"

    async def session():
        async with async_playwright() as p:
            browser = await p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
            page = await browser.new_page(viewport={"width": 1100, "height": 750})
            page.set_default_timeout(TIMEOUT_MS)
            errors = []
            page.on("pageerror", lambda e: errors.append(str(e)))
            await page.goto(page_path.as_uri())
            canvas = await _until_drawn(page)
            await browser.close()
            return errors, canvas

    errors, canvas = asyncio.run(session())
    assert errors == []
    assert _drawn(canvas)


def _column_groups(mask: np.ndarray, gap: int = 20) -> int:
    """Runs of image columns holding changed pixels, runs closer than `gap` columns counted as one."""
    cols = np.flatnonzero(mask.sum(axis=0) >= 3)
    return 0 if len(cols) == 0 else 1 + int((np.diff(cols) > gap).sum())


def test_side_by_side_page_shows_one_label_per_arm(tmp_path):
    """serve --controllers 1 5 6 in Chromium: the canvas shows three arms' labels, each in a place of its own
    (the pixels that change when the labels are hidden form three separate groups across the view)."""
    from PIL import Image
    from playwright.async_api import async_playwright

    from opspace_lab.server import serve, shutdown

    app, lab, server = serve("127.0.0.1", _free_port(), recordings=None, block=False, controllers=["1", "5", "6"])
    lab.post(commands.Pause(True))  # a still scene: only the labels change below
    url = f"http://127.0.0.1:{server.get_port()}"

    async def session():
        async with async_playwright() as p:
            browser = await p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
            page = await browser.new_page(viewport={"width": 1366, "height": 768})
            page.set_default_timeout(TIMEOUT_MS)
            await page.goto(url)
            await _until_drawn(page)
            await until(lambda: lab.paused)
            canvas = page.locator("canvas").first
            await page.wait_for_timeout(1000)  # the paused pose reached the page
            shown = await canvas.screenshot()
            for scene in app.scenes:
                scene.label.visible = False
            loop = asyncio.get_running_loop()
            deadline = loop.time() + 120
            while True:  # until the page has drawn the change
                hidden = await canvas.screenshot()
                if hidden != shown or loop.time() > deadline:
                    break
                await page.wait_for_timeout(250)
            await page.wait_for_timeout(1000)
            hidden = await canvas.screenshot()
            await browser.close()
            return shown, hidden

    try:
        shown, hidden = asyncio.run(session())
    finally:
        shutdown(app, lab, server)
    ARTIFACTS.mkdir(exist_ok=True)
    (ARTIFACTS / "side_by_side.png").write_bytes(shown)
    a, b = (np.asarray(Image.open(io.BytesIO(x)).convert("L")).astype(int) for x in (shown, hidden))
    changed = np.abs(a - b) > 60
    assert changed.sum() > 100  # the labels were drawn
    assert _column_groups(changed) == 3


def _project(camera, point, width: int, height: int) -> tuple[float, float]:
    """A world point's pixel on the page, through the browser's own camera (viser: OpenCV convention, +z looking,
    -y up; fov vertical)."""
    import mujoco

    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, np.asarray(camera.wxyz, float))
    R = R.reshape(3, 3)
    x, y, z = R.T @ (np.asarray(point, float) - np.asarray(camera.position, float))
    f = 0.5 * height / np.tan(0.5 * camera.fov)
    return width / 2 + f * x / z, height / 2 + f * y / z


def _outline_pixels(png: bytes) -> int:
    """How many pixels of a screenshot are viser's hover outline (0xfbff00 at 0.8 opacity, drawn as about
    (234, 232, 135): pale yellow; the orange trace and the cup have far less green)."""
    from PIL import Image

    r, g, b = np.moveaxis(np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int), -1, 0)
    return int(((r > 200) & (g > 200) & (b < 170) & (r - b > 60)).sum())


# At 1366x768 only: 1920x1080 (93 s of CI's 29 min) is the lecture's second window size in
# test_classroom_browser.py, with eight arms, its plots and controls
@pytest.mark.parametrize("size", [(1366, 768)])
def test_a_teacher_sees_the_plots_and_a_mouse_drag_pushes_the_arm(tmp_path, size):
    """At a laptop's window size: the plot canvases lie inside the viewport, not blank, their legends read the newest
    sample; the forearm is outlined under the pointer; a real mouse drag on it, at its projected screen position,
    pushes the arm (a drag force in the recording, on that link) with the force its pixels mean: 0.2 N a pixel."""
    from playwright.async_api import async_playwright

    from opspace_lab.record.reader import read_recording, recorded_pushes
    from opspace_lab.server import serve, shutdown

    width, height = size
    app, lab, server = serve("127.0.0.1", _free_port(), recordings=tmp_path, block=False)
    url = f"http://127.0.0.1:{server.get_port()}"

    async def session():
        async with async_playwright() as p:
            browser = await p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
            page = await browser.new_page(viewport={"width": width, "height": height})
            page.set_default_timeout(TIMEOUT_MS)
            await page.goto(url)
            await _until_drawn(page)
            await until(lambda: len(lab.snapshot().arms[0].history) > 90)  # three seconds of plot samples
            plots = page.locator(".uplot canvas")
            await plots.first.wait_for(state="visible")
            await page.wait_for_timeout(1500)  # the plots drawn with the history
            boxes, pngs = [], []
            for i in range(await plots.count()):
                if await plots.nth(i).is_visible():
                    boxes.append(await plots.nth(i).bounding_box())
                    pngs.append(await plots.nth(i).screenshot())
            shot = await page.screenshot()
            lab.post(commands.Pause(True))  # a still arm to aim at
            await until(lambda: lab.paused)
            h = lab.snapshot().arms[0].history  # paused: the newest sample, which every legend shows
            last = (h.t[-1], h.position_error[-1], h.orientation_error[-1], h.elbow_displacement[-1])
            # once the page has drawn it: a page software-rendered beside another test draws a second or more
            # behind (CI: the elbow plot's legend still read its first sample 1 s after the pause)
            loop = asyncio.get_running_loop()
            deadline = loop.time() + 60
            while True:
                legend = await page.eval_on_selector_all(".uplot .u-legend", "ls => ls.map(l => Array.from("
                                                         "l.querySelectorAll('.u-value'), v => v.textContent))")
                if _legends_at(legend, last[0]) or loop.time() > deadline:
                    break
                await page.wait_for_timeout(250)
            camera = next(iter(server.get_clients().values())).camera
            sim = lab.arm.runner.sim
            forearm = 0.5 * (sim.data.xpos[sim.model.body("R_EB").id] + sim.data.xpos[sim.model.body("R_WR").id])
            u, v = _project(camera, forearm, width, height)
            canvas = page.locator("canvas").first
            await page.mouse.move(5, height - 5)
            away = await canvas.screenshot()
            await page.mouse.move(u, v)  # hovering: viser outlines a clickable link
            deadline, over = loop.time() + 60, away  # until it is drawn (OUTLINE_PX more than away)
            while not _outlined(over, away) and loop.time() < deadline:
                await page.wait_for_timeout(250)
                over = await canvas.screenshot()
            await page.mouse.down()
            await page.mouse.move(u, v - 60, steps=12)
            await until(lambda: lab.arm.drag_owner is not None, 30)
            t_grab = lab.arm.runner.t
            lab.post(commands.Pause(False))
            await until(lambda: lab.arm.runner.t > t_grab + 0.5, 60)  # half a second of sim time held
            await page.mouse.up()
            await until(lambda: lab.arm.drag_owner is None, 30)
            await browser.close()
            return boxes, pngs, shot, (u, v), last, legend, away, over, t_grab

    try:
        boxes, pngs, shot, aim, last, legend, away, over, t_grab = asyncio.run(session())
        events = [text for _, text in lab.arm.events]
    finally:
        shutdown(app, lab, server)
    ARTIFACTS.mkdir(exist_ok=True)
    (ARTIFACTS / f"lab_{width}x{height}.png").write_bytes(shot)
    assert len(boxes) == 2  # hand position error and elbow displacement (no orientation plot on this task)
    for box, png in zip(boxes, pngs):
        assert box["x"] >= 0 and box["y"] >= 0 and box["x"] + box["width"] <= width
        assert box["y"] + box["height"] <= height, f"a plot below the fold at {width}x{height}: {box}"
        assert _drawn(png)
    assert 0 < aim[0] < width and 0 < aim[1] < height
    # the legends read the newest sample: t, then the hand error and the elbow displacement in mm (the hidden
    # orientation plot's legend is not in the page)
    shown = [[float(v.replace(",", "")) for v in values] for values in legend]
    assert len(shown) == 2, legend
    assert shown[0][0] == pytest.approx(last[0], abs=2e-3) and shown[1][0] == pytest.approx(last[0], abs=2e-3)
    assert shown[0][1] == pytest.approx(1000 * last[1], abs=2e-3)
    assert shown[1][1] == pytest.approx(1000 * last[3], abs=2e-3)
    # the grabbable link is outlined under the pointer (yellow pixels that are not there with the pointer away)
    (ARTIFACTS / f"hover_{width}x{height}.png").write_bytes(over)
    assert _outlined(over, away), (_outline_pixels(away), _outline_pixels(over))
    starts = [e for e in events if e.startswith("drag start:")]
    assert starts, f"no drag from the mouse at {aim} (events: {events[-5:]})"
    link = starts[0].split()[2]
    rec = read_recording(lab.session.dir / lab.session.segments[-1]["file"], entities=("/perturbation/**",))
    pushes = recorded_pushes(rec)
    on = np.array([name == link for name in pushes["link"]])
    assert on.sum() > 50 and np.abs(pushes["force"][on]).max() > 0.5
    # the mouse's 60 px pull a spring of 60 x 2/3 mm (server/pointer.py, from this page's own camera and window):
    # 12 N at 300 N/m, less as the link gives way, a few newtons more from the spring's damping as it moves; over
    # the drag's first 0.2 s of sim time: held longer, the task carries the elbow on and stretches the spring (12.6
    # and 11.8 N at the start, 18-23 N 0.6 s later, measured; the whole hold's peak failed the bound 2 runs in 10)
    early = on & (pushes["t"] <= t_grab + 0.2)
    peak = float(np.linalg.norm(pushes["force"][early], axis=1).max())
    assert 60 * N_PER_PX / 2 <= peak <= 60 * N_PER_PX * 1.6, peak


def test_the_page_says_which_law_was_replaced_and_why(tmp_path, monkeypatch):
    """serve --controllers 5 --law (a law that raises SystemExit at t = 1 s; reset once the page shows the arms, so
    that it fails again while the page watches): the page's status names arm 2, the law, the step and the cause,
    and says controller 5 runs the arm now (the guest's failure, on every page)."""
    from playwright.async_api import async_playwright

    from opspace_lab.control.external import parse_law
    from opspace_lab.server import serve, shutdown

    monkeypatch.setenv("BAD_LAW_AFTER", "1.0")
    law = parse_law(f"{Path(__file__).resolve().parents[1] / 'opspace_lab' / 'perf' / 'misbehaving_laws.py'}:Exits")
    app, lab, server = serve("127.0.0.1", _free_port(), recordings=tmp_path, block=False, controllers=[5, law])
    url = f"http://127.0.0.1:{server.get_port()}"

    async def session():
        async with async_playwright() as p:
            browser = await p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
            page = await browser.new_page(viewport={"width": 1366, "height": 768})
            page.set_default_timeout(TIMEOUT_MS)
            await page.goto(url)
            await _until_drawn(page)
            lab.post(commands.Reset())  # the law again, in a fresh guest, from t = 0: it exits at 1 s, watched now
            notice = page.get_by_text("Arm 2: Exits.command raised SystemExit: 3", exact=False)
            await notice.first.wait_for(state="visible")
            text = await notice.first.inner_text()
            shot = await page.screenshot()
            await browser.close()
            return text, shot

    try:
        text, shot = asyncio.run(session())
        arm = lab.arms[1].settings.controller
    finally:
        shutdown(app, lab, server)
    ARTIFACTS.mkdir(exist_ok=True)
    (ARTIFACTS / "guest_replaced.png").write_bytes(shot)
    assert "at control step" in text and "Controller 5 runs the arm now" in text, text
    assert arm == 5
