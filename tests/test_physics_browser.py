"""The physics views in Debian's Chromium (issue 40, item 5): `serve --controllers all` at 1366x768, the Physics
folder's three checkboxes ticked on the page. Before: none of their nodes is in the page's scene tree (off costs
nothing); after: the twins' links, the ellipsoids and 5's leak arrow are (viser's scene tree, read through the
client's E2E shim window.__viserSceneTree), the picture changes at the hands, and a drag separates the arms from
their ghosts, which the elbow plot (retitled) draws. Screenshots under /tmp/shots/physics/. Needs /usr/bin/chromium."""

import asyncio
import io
import os
import shutil
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from opspace_lab.live import commands
from opspace_lab.server.plots import TWIN_TITLE
from tests.support import free_port, until

pytestmark = pytest.mark.browser  # run alone, after the rest (pyproject.toml: markers)

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
        "--disable-sync", "--no-first-run", "--enable-unsafe-swiftshader"]
TIMEOUT_MS = 300_000
WAIT_S = 300.0  # [s] the most any condition is waited for (eight arms on software WebGL draw slowly)
SHOTS = Path("/tmp/shots/physics")
VIEW = (0, 0, 966, 768)  # [px] the 3D view left of the panel at 1366x768 (test_classroom_browser.PANEL_LEFT)
LABELS = ("Ghost twin (the elbow plot: its distance from it)", "Hand's inertia ellipsoid (eq. 50)",
          "5's null-space leak (eq. 48)")
# the page's scene tree: every node's name under /physics and whether it is visible
NODES = ("() => Object.entries(window.__viserSceneTree ? window.__viserSceneTree.getState() : {})"
         ".filter(([k]) => k.startsWith('/physics')).map(([k, v]) => [k, v && v.message && v.message.props ? "
         "v.message.props.visible !== false : true])")
PLOT_TITLES = ("() => Array.from(document.querySelectorAll('.uplot .u-title')).map(e => e.textContent)")

if not (shutil.which(CHROMIUM) and __import__("importlib").util.find_spec("playwright")):
    if os.environ.get("OPSPACE_LAB_REQUIRE_BROWSER"):
        raise RuntimeError(f"the browser tests need {CHROMIUM} and playwright")
    pytest.skip(f"no {CHROMIUM} or playwright here (CI installs both)", allow_module_level=True)


def _rgb(png: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))


async def _still(page, box, timeout_s: float = WAIT_S):
    """Screenshots until two in a row agree inside box, all but 0.2 % of its pixels within 8 (the paused scene,
    drawn): (held, png)."""
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout_s
    crop = lambda png: _rgb(png)[box[1]:box[3], box[0]:box[2]]  # noqa: E731
    last = await page.screenshot()
    while loop.time() < deadline:
        await page.wait_for_timeout(500)
        png = await page.screenshot()
        if (np.abs(crop(png).astype(int) - crop(last)).max(axis=2) > 8).mean() < 0.002:
            return True, png
        last = png
    return False, last


async def _nodes(page, cond, timeout_s: float = WAIT_S):
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout_s
    while True:
        nodes = dict(await page.evaluate(NODES))
        if cond(nodes) or loop.time() > deadline:
            return cond(nodes), nodes
        await page.wait_for_timeout(250)


@pytest.fixture(scope="module")
def shown():
    """One page of the eight-arm lab: its scene tree and pictures before and after the checkboxes, and 1.5 s into
    a drag of arm 5's elbow (mirrored to every arm) with the twins on."""
    from playwright.async_api import async_playwright

    from opspace_lab.server import serve, shutdown

    app, lab, server = serve("127.0.0.1", free_port(), recordings=None, block=False, controllers=["all"])
    lab.post(commands.Pause(True))  # a paused lab sends no frames while the page loads
    m: dict = {}

    async def session():
        async with async_playwright() as p:
            browser = await p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
            page = await browser.new_page(viewport={"width": 1366, "height": 768})
            page.set_default_timeout(TIMEOUT_MS)
            await page.goto(f"http://127.0.0.1:{server.get_port()}")
            await page.get_by_text("Physics", exact=True).first.wait_for(state="visible")
            note = page.locator(".mantine-Notification-root").filter(has_text="Software WebGL")
            if await note.count():
                await note.first.locator(".mantine-Notification-closeButton").click()
            lab.post(commands.Pause(False))
            assert await until(lambda: lab.t > 3.0, WAIT_S)
            lab.post(commands.Pause(True))
            assert await until(lambda: lab.paused, WAIT_S)
            held, m["off"] = await _still(page, VIEW)
            assert held, "the paused scene never held still"
            m["nodes_off"] = dict(await page.evaluate(NODES))
            m["server_off"] = (dict(app.row.physics.twins), app.row.physics.ellipsoids, app.row.physics.leaks)
            await page.get_by_text("Physics", exact=True).first.click()  # the folder, folded at load
            for label in LABELS:
                await page.get_by_text(label, exact=True).click()
            assert await until(lambda: lab.shown.twin and lab.shown.inertia and lab.shown.leak, WAIT_S)
            held, m["nodes_on"] = await _nodes(page, lambda n: any("/twins/" in k for k in n)
                                               and "/physics/inertia" in n and "/physics/leak" in n)
            assert held, f"the physics nodes never reached the page: {sorted(m['nodes_on'])}"
            held, m["on"] = await _still(page, VIEW)
            assert held, "the scene with the physics views never held still"
            m["snap_on"] = lab.snapshot()
            lab.post(commands.Pause(False))
            elbow, t0 = lab.arms[4].runner.sim.elbow_position(), lab.t  # arm 5's elbow pulled 12 cm up (mirrored)
            lab.post(commands.DragStart(1, "R_EB", tuple(elbow), tuple(elbow + (0.0, 0.0, 0.12)), 4))
            assert await until(lambda: lab.t > t0 + 1.5, WAIT_S)
            lab.post(commands.Pause(True))
            assert await until(lambda: lab.paused, WAIT_S)
            held, m["dragged"] = await _still(page, VIEW)
            m["snap_dragged"] = lab.snapshot()
            m["titles"] = await page.evaluate(PLOT_TITLES)
            client = next(iter(server.get_clients().values()))
            cam = client.camera  # its values as the pictures were taken (the handle follows the page)
            m["camera"] = SimpleNamespace(wxyz=np.array(cam.wxyz), position=np.array(cam.position), fov=cam.fov)
            o = app.row.offsets[4]  # arm 5 (controller 5) up close, as the one-arm view frames its arm
            client.camera.position, client.camera.look_at = tuple(o + (0.5, 1.2, 0.18)), tuple(o + (0.12, 0.3, -0.15))
            held, m["zoom"] = await _still(page, VIEW)
            await browser.close()

    try:
        asyncio.run(session())
    finally:
        shutdown(app, lab, server)
    SHOTS.mkdir(parents=True, exist_ok=True)
    for name in ("off", "on", "dragged", "zoom"):
        (SHOTS / f"physics_{name}_1366x768.png").write_bytes(m[name])
    m["offsets"] = app.row.offsets
    return m


def _project(camera, points, width: int = 1366, height: int = 768) -> np.ndarray:
    """World points (K, 3) -> pixels (K, 2) through the page's camera (viser: OpenCV convention, vertical fov)."""
    import mujoco

    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, np.asarray(camera.wxyz, float))
    p = (np.asarray(points, float) - np.asarray(camera.position, float)) @ R.reshape(3, 3)
    f = 0.5 * height / np.tan(0.5 * camera.fov)
    return np.column_stack([width / 2 + f * p[:, 0] / p[:, 2], height / 2 + f * p[:, 1] / p[:, 2]])


def test_off_no_physics_node_is_made_or_sent(shown):
    """Before the checkboxes: the row made no physics node and the page's scene tree holds none."""
    twins, ellipsoids, leaks = shown["server_off"]
    assert twins == {} and ellipsoids is None and leaks is None
    assert shown["nodes_off"] == {}


def test_on_the_twins_ellipsoids_and_leak_are_in_the_pages_scene_tree(shown):
    """After the three checkboxes: a ghost batched mesh per link, the ellipsoids and the leak arrow, visible, in the
    page's own scene tree; the lab's snapshots carry them for every arm (the leak for controller 5's alone)."""
    nodes = shown["nodes_on"]
    twins = [k for k in nodes if k.startswith("/physics/twins/")]
    assert len(twins) == len(shown["snap_on"].arms[0].xpos)  # one per link
    assert all(nodes[k] for k in [*twins, "/physics/inertia", "/physics/leak"])
    snaps = shown["snap_on"].arms
    assert all(s.twin_xpos is not None and s.inertia is not None for s in snaps)
    assert [s.status.controller for s in snaps if s.leak is not None] == [5]


def test_the_ellipsoids_change_the_picture_at_every_hand(shown):
    """At each arm's hand (projected through the page's camera) the picture with the views on differs from the
    one without in a 24 px box: the gold ellipsoid is drawn there."""
    off, on = _rgb(shown["off"]).astype(int), _rgb(shown["on"]).astype(int)
    hands = np.stack([s.hand for s in shown["snap_on"].arms]) + shown["offsets"]
    for i, (x, y) in enumerate(_project(shown["camera"], hands)):
        x0, y0 = int(x) - 12, int(y) - 12
        diff = np.abs(on[y0:y0 + 24, x0:x0 + 24] - off[y0:y0 + 24, x0:x0 + 24]).max(axis=2)
        assert (diff > 30).mean() > 0.2, (i, (diff > 30).mean())


def test_a_drag_separates_the_arms_from_their_ghosts_and_the_elbow_plot_says_so(shown):
    """1.5 s into a mirrored drag, every arm's elbow is away from its twin's (5's by more than 5 mm), the twins
    drawn at their own undragged pose, and the elbow plot is titled as the twin's gap."""
    snaps = shown["snap_dragged"].arms
    gaps = [float(s.twin_gap[1, -1]) for s in snaps]
    assert min(gaps) > 1e-4 and gaps[4] > 5e-3, gaps
    assert TWIN_TITLE in shown["titles"]
