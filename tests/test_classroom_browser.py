"""A lecture with the lab in Debian's Chromium (issue 25): eight arms at 1366x768 and 1920x1080, measured on the page
(arm heights and label boxes through the browser's own camera, and the arms' and labels' colours in those boxes),
the plots and the demo's controls on one screen, the elbow plot's line read through a push pressed on the page;
and a watcher's page that says so, and shows its refusal, at the top. Needs /usr/bin/chromium (CI installs it)."""

import asyncio
import io
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from opspace_lab.server import commands, layout
from opspace_lab.server.plots import arm_color
from opspace_lab.server.scene import tint
from tests.support import free_port, until

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
        "--disable-sync", "--no-first-run", "--enable-unsafe-swiftshader"]
TIMEOUT_MS = 180_000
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


@pytest.mark.parametrize("size", [(1366, 768), (1920, 1080)], ids=["1366x768", "1920x1080"])
def test_eight_arms_read_at_a_distance_and_a_push_shows_in_the_elbow_plot(size):
    """serve --controllers all in Chromium: every arm at least 150 px tall and inside the view left of the panel,
    its links drawn in its tint; every label box at least 20 px tall, centred over its own arm, inside the view,
    overlapping no other, its text in the arm's colour; the plots and the demo's controls (controller, task,
    preset, the realistic preset, Kp, Kd, the push) inside the window together; after the push pressed on the
    page, the elbow plot's line for controller 5, as the page draws it, reads at least 5 mm and 5x its largest
    value before the push (0: nothing pushed it), and the lab's own peak; after a switch on the page, each plot's x
    range still holds its newest sample."""
    from PIL import Image
    from playwright.async_api import async_playwright

    from opspace_lab.server import serve, shutdown

    width, height = size
    app, lab, server = serve("127.0.0.1", free_port(), recordings=None, block=False, controllers=["all"])

    async def session():
        async with async_playwright() as p:
            browser = await p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
            page = await browser.new_page(viewport={"width": width, "height": height})
            page.set_default_timeout(TIMEOUT_MS)
            await page.goto(f"http://127.0.0.1:{server.get_port()}")
            await page.locator(".uplot canvas").first.wait_for(state="visible")
            close = page.locator(".mantine-Notification-closeButton")  # headless Chromium's software-WebGL note
            if await close.count():
                await close.first.click()
            await until(lambda: len(server.get_clients()) == 1 and lab.t > 9.0)  # a whole quiet cycle seen
            lab.post(commands.Pause(True))
            await until(lambda: lab.paused)
            await page.wait_for_timeout(2500)  # the paused pose and the labels reached the page
            shot = await page.screenshot()
            camera = next(iter(server.get_clients().values())).camera
            controls = {}
            for name in ("Controller", "Task", "Preset"):
                controls[name] = await page.get_by_label(name, exact=True).bounding_box()
            for name in ("Kp [1/s]", "Kd [1/s]"):  # the selected arm runs controller 1: velocity-based units
                controls[name] = await page.get_by_text(name, exact=True).bounding_box()
            for name in ("Realistic preset: sarcos", "Push the elbow (10 N, 0.5 s)"):
                controls[name] = await page.get_by_role("button", name=name).bounding_box()
            shown = page.locator(".uplot")  # the orientation plot is not in the page on a position task
            plots = [await shown.nth(i).bounding_box() for i in range(await shown.count())]
            lab.post(commands.Pause(False))
            await page.get_by_role("button", name="Push the elbow (10 N, 0.5 s)").click()
            await until(lambda: any(a.runner.push is not None and a.runner.t > a.runner.push.start + 3.0
                                     for a in lab.arms), 120)
            t_push = lab.arms[4].runner.push.start
            loop = asyncio.get_running_loop()
            end, drawn = loop.time() + 60.0, None
            while loop.time() < end:  # what the elbow plot draws, once it holds 3 s after the push
                drawn = await page.evaluate(DRAWN)
                elbow = [d for title, d, _ in drawn if title.startswith("elbow")]
                if elbow and len(elbow[0][0]) and elbow[0][0][-1] > t_push + 3.0:
                    break
                await page.wait_for_timeout(250)
            truth = 1000 * lab.snapshot().arms[4].history.elbow_displacement.max()  # the lab's own samples
            await page.get_by_label("Controller", exact=True).click()  # arm 1 to 6: its lines renamed
            await page.get_by_role("option", name="6: gauss").click()
            await until(lambda: lab.arms[0].settings.controller == 6, 60)
            t_switch = lab.t
            end, ranges = loop.time() + 60.0, []
            while loop.time() < end:  # every plot still shows its newest samples, after the switch
                drawn = await page.evaluate(DRAWN)
                ranges = [(d[0][-1], x) for _, d, x in drawn if len(d[0])]
                if ranges and all(t > t_switch + 1.0 for t, _ in ranges):
                    break
                await page.wait_for_timeout(250)
            await browser.close()
            return shot, camera, controls, plots, t_push, elbow[0], ranges, truth

    try:
        shot, camera, controls, plots, t_push, elbow, ranges, truth = asyncio.run(session())
        arms, labels = _boxes(lab, app, camera, size)
    finally:
        shutdown(app, lab, server)
    ARTIFACTS.mkdir(exist_ok=True)
    (ARTIFACTS / f"classroom_{width}x{height}.png").write_bytes(shot)
    img = np.asarray(Image.open(io.BytesIO(shot)).convert("RGB"))
    right = PANEL_LEFT[width]
    for i, (x0, y0, x1, y1) in enumerate(arms):
        assert y1 - y0 >= 150, (i, y1 - y0)
        assert 0 <= x0 and x1 <= right and 0 <= y0 and y1 <= height, (i, (x0, y0, x1, y1))
        if len(set(arm_color(i))) > 1:  # its links in its tint (arm 8's, tab10's grey, has no hue to find)
            assert _hued(img, tint(i), (x0, y0, x1, y1)) > 150, i
    for i, (x0, y0, x1, y1) in enumerate(labels):
        assert y1 - y0 >= 20 and 0 <= x0 and x1 <= right and 0 <= y0, (i, (x0, y0, x1, y1))
        a = arms[i]
        assert abs((x0 + x1) / 2 - (a[0] + a[2]) / 2) < 0.1 * (a[2] - a[0]), i  # over its own arm
        assert a[1] > y1 - 0.05 * (y1 - y0)  # above its arm
        assert _near(img, arm_color(i), (x0, y0, x1, y1)) > 100, i  # its text in the arm's colour, unlit
        for j in range(i):
            b = labels[j]
            assert x1 <= b[0] or b[2] <= x0 or y1 <= b[1] or b[3] <= y0, (i, j)  # never over another
    for name, box in controls.items():
        assert box is not None and box["y"] + box["height"] <= height and box["x"] >= right, (name, box)
    shown = [b for b in plots if b is not None and b["height"] > 0]
    assert len(shown) == 2 and all(b["y"] + b["height"] <= height for b in shown), shown
    t, five = np.asarray(elbow[0]), np.asarray(elbow[5])  # the plot's time and controller 5's line, as drawn
    before, after = five[t < t_push], five[(t >= t_push) & (t < t_push + 3.0)]
    assert len(before) > 30 and len(after) > 30
    assert after.max() >= 5.0 and after.max() >= 5 * before.max(), (before.max(), after.max())
    assert after.max() == pytest.approx(truth, abs=0.01)  # the lab's own samples, drawn
    assert len(ranges) == 2 and all(lo <= t <= hi + 0.5 and hi - lo > 5.0 for t, (lo, hi) in ranges), ranges


def test_a_watcher_sees_that_it_watches_and_its_refusal_at_the_top():
    """With a token, at 1366x768: the instructor's page drives once the token is entered; a watcher's page has
    "You are watching" and its token field at the top of its panel, and a change it tries is set back and said
    there ("Refused"), on its page only."""
    from playwright.async_api import async_playwright

    from opspace_lab.server import serve, shutdown

    app, lab, server = serve("127.0.0.1", free_port(), recordings=None, block=False, controllers=["5", "6"],
                             token="lecture-7")
    url = f"http://127.0.0.1:{server.get_port()}"

    async def session():
        async with async_playwright() as p:
            browser = await p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
            teacher = await browser.new_page(viewport={"width": 1366, "height": 768})
            student = await browser.new_page(viewport={"width": 1366, "height": 768})
            for page in (teacher, student):
                page.set_default_timeout(TIMEOUT_MS)
                await page.goto(url)
                await page.get_by_text("You are watching", exact=False).first.wait_for(state="visible")
            token = 'xpath=following::input[1]'  # the text field after its label (viser's inputs carry no aria label)
            await teacher.get_by_text("Instructor token", exact=True).locator(token).fill("lecture-7")
            await teacher.get_by_role("button", name="Drive (instructor)").click()
            await teacher.get_by_text("This browser drives the lab.").wait_for(state="visible")
            note = await student.get_by_text("You are watching", exact=False).first.bounding_box()
            field = await student.get_by_text("Instructor token", exact=True).locator(token).bounding_box()
            status = await student.get_by_text("t = ", exact=False).first.bounding_box()
            await student.get_by_role("button", name="Push the elbow (10 N, 0.5 s)").click()
            await student.get_by_text("Refused", exact=False).first.wait_for(state="visible")
            refused = await student.get_by_text("Refused", exact=False).first.bounding_box()
            on_teacher = await teacher.get_by_text("Refused", exact=False).count()
            await browser.close()
            return note, field, status, refused, on_teacher

    try:
        note, field, status, refused, on_teacher = asyncio.run(session())
        pushed = any(arm.runner.push is not None for arm in lab.arms)
    finally:
        shutdown(app, lab, server)
    assert note["y"] < status["y"] and field["y"] < status["y"]  # above the status line and the plots
    assert field["y"] + field["height"] <= 768 and refused["y"] < status["y"] + 30
    assert on_teacher == 0 and not pushed
