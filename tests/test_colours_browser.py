"""Issue 40, items 3 and 4, in Debian's Chromium at 1366x768 on one page of `serve --controllers all` (no token:
the page drives): each arm's links and label drawn in its controller's colour (record.palette), viser's
software-WebGL note over no label, and after a push each plot's y ticks as uPlot drew them (numbered from 0, the
range at least the plot's span) and the readout of every arm's peaks as the lab measured them. One page, so that a
loaded two-core machine draws it in minutes (tests/test_classroom_browser.py holds the lecture of two pages).
Every wait is on a condition, asserted. Needs /usr/bin/chromium (CI installs it)."""

import asyncio
import io

import numpy as np
import pytest

from opspace_lab.live import commands
from opspace_lab.record.palette import controller_color
from opspace_lab.server.scene import tint
from tests.pages import (
    ARGS,
    ARTIFACTS,
    CHROMIUM,
    PANEL_LEFT,
    PUSH,
    TICKS,
    TIMEOUT_MS,
    WAIT_S,
    _boxes,
    _hued,
    _near,
    _palette_counts,
    _readout,
    _software_note,
    _still,
    check_ticks,
)
from tests.support import free_port, until

pytestmark = pytest.mark.browser  # run alone, after the rest (pyproject.toml: markers)
SHOTS = ("colours_1366_paused.png", "colours_1366_after_push.png")


@pytest.fixture(scope="module")
def page_of_eight():
    from playwright.async_api import async_playwright

    from opspace_lab.server import serve, shutdown

    app, lab, server = serve("127.0.0.1", free_port(), recordings=None, block=False, controllers=["all"])
    m: dict = {}

    async def session():
        async with async_playwright() as p:
            browser = await p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
            page = await browser.new_page(viewport={"width": 1366, "height": 768})
            page.set_default_timeout(TIMEOUT_MS)
            await page.goto(f"http://127.0.0.1:{server.get_port()}")
            await page.get_by_text("hand position error", exact=False).first.wait_for(state="visible")
            m["note_at_load"] = await _software_note(page)
            assert await until(lambda: bool(server.get_clients()) and lab.t > 9.0, WAIT_S)  # a quiet cycle
            lab.post(commands.Pause(True))
            assert await until(lambda: lab.paused, WAIT_S)
            held, m["paused"] = await _still(page, (0, 0, PANEL_LEFT[1366], 768))
            assert held, "the paused scene never held still"
            camera = next(iter(server.get_clients().values())).camera
            m["boxes"] = _boxes(lab, app, camera, (1366, 768))
            m["controllers"] = [a.settings.controller for a in lab.arms]
            m["note"] = await _software_note(page)
            lab.post(commands.Pause(False))
            await page.get_by_role("button", name=PUSH).click()  # every arm pushed at one sim instant
            assert await until(lambda: all(s.history.push is not None and s.history.push.done
                                           for s in lab.snapshot().arms), WAIT_S)
            m["peaks"] = [(s.status.controller, s.history.push) for s in lab.snapshot().arms]
            m["readout"] = await _readout(page, m["peaks"])
            m["readout_box"] = await page.locator(".opspace-readout").bounding_box()
            m["ticks"] = await page.evaluate(TICKS)
            m["push_box"] = await page.get_by_role("button", name=PUSH).bounding_box()
            m["after_push"] = await page.screenshot()
            await browser.close()

    try:
        asyncio.run(session())
    finally:
        shutdown(app, lab, server)
    ARTIFACTS.mkdir(exist_ok=True)
    for name, key in zip(SHOTS, ("paused", "after_push")):
        (ARTIFACTS / name).write_bytes(m[key])
    return m


def test_each_arm_is_drawn_in_its_controllers_colour_and_the_note_covers_no_label(page_of_eight):
    """Every arm's links hued as its controller's tint; every label card drawn in its controller's colour (its
    pixels nearest that colour's blend with white, 4x any other controller's), with pixels of that very colour;
    viser's software-WebGL note (headless Chromium renders in software) on the page and over no label, at load
    and paused."""
    from PIL import Image

    m = page_of_eight
    img = np.asarray(Image.open(io.BytesIO(m["paused"])).convert("RGB"))
    arms, labels = m["boxes"]
    assert m["controllers"] == list(range(1, 9))
    for i, (box, card) in enumerate(zip(arms, labels)):
        c = m["controllers"][i]
        assert _hued(img, tint(c), box) > 150, i
        counts = _palette_counts(img, card)
        assert counts[c] > 200 and all(counts[c] > 4 * n for k, n in counts.items() if k != c), (i, counts)
        assert _near(img, controller_color(c), card, tol=60) > 50, i
    for note in (m["note_at_load"], m["note"]):
        assert note is not None
        for x0, y0, x1, y1 in labels:
            assert (note["x"] + note["width"] <= x0 or x1 <= note["x"] or note["y"] + note["height"] <= y0
                    or y1 <= note["y"]), (note, (x0, y0, x1, y1))


def test_after_a_push_the_ticks_read_their_unit_and_the_readout_each_arms_peaks(page_of_eight):
    """Each shown plot's y axis as uPlot drew it: numbered ticks from "0" labelled with the plot's unit, its
    range at least the plot's span; the readout reads every arm's peaks as the lab measured them, inside the panel, the push button on the
    screen under it."""
    m = page_of_eight
    check_ticks(m["ticks"])
    assert f"t = {max(p.t for _, p in m['peaks']):.1f} s" in m["readout"]
    five, one = dict(m["peaks"])[5], dict(m["peaks"])[1]
    assert five.elbow > 3 * one.elbow  # the push's physics in the readout: 5's null space gives way
    box, push = m["readout_box"], m["push_box"]
    assert box["x"] >= PANEL_LEFT[1366] and box["y"] + box["height"] <= push["y"] + 1, (box, push)
    assert push["y"] + push["height"] <= 768, push
