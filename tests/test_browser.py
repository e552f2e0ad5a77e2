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

ARTIFACTS = Path(__file__).resolve().parent.parent / "test-artifacts"
CHROMIUM = "/usr/bin/chromium"
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
        "--disable-sync", "--no-first-run", "--enable-unsafe-swiftshader"]

if not (shutil.which(CHROMIUM) and __import__("importlib").util.find_spec("playwright")):
    if os.environ.get("OPSPACE_LAB_REQUIRE_BROWSER"):
        raise RuntimeError(f"the browser tests need {CHROMIUM} and playwright")
    pytest.skip(f"no {CHROMIUM} or playwright here (CI installs both)", allow_module_level=True)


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
            errors = []
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append(str(e)))
            await page.goto(url)
            await page.wait_for_timeout(5000)
            shot = await page.screenshot()
            canvas = await page.locator("canvas").first.screenshot()
            dropdown = page.get_by_label("Controller", exact=True)
            shown = await dropdown.input_value()
            await dropdown.click()
            await page.get_by_role("option", name="6: Gauss control (Khatib 1987)").click()
            await page.wait_for_timeout(1000)
            await browser.close()
            return errors, shot, canvas, shown

    try:
        errors, shot, canvas, shown = asyncio.run(session())
        controller_after = lab.settings.controller
        events = [text for _, text in lab.events]
    finally:
        shutdown(app, lab, server)
    ARTIFACTS.mkdir(exist_ok=True)
    (ARTIFACTS / "lab.png").write_bytes(shot)
    assert errors == []
    img = np.asarray(Image.open(io.BytesIO(canvas)).convert("RGB")).astype(int)
    background = np.median(img.reshape(-1, 3), axis=0)
    differs = np.abs(img - background).sum(axis=2) > 40
    assert differs.mean() > 0.02  # the arm, the pedestal and the grid are drawn, not a blank canvas
    assert len(np.unique(img.reshape(-1, 3)[::7], axis=0)) > 50
    assert shown.startswith("5: Simplified acceleration control var. 2")
    assert controller_after == 6 and any(e.startswith("controller -> 6") for e in events)


def test_an_exported_scene_plays_from_disk():
    """Opened as a file, with no server, the exported page draws the arm on its canvas."""
    from PIL import Image
    from playwright.async_api import async_playwright

    page_path = Path(__file__).resolve().parent.parent / "static_scenes" / "figure8_slow_c5.html"

    async def session():
        async with async_playwright() as p:
            browser = await p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
            page = await browser.new_page(viewport={"width": 1100, "height": 750})
            errors = []
            page.on("pageerror", lambda e: errors.append(str(e)))
            await page.goto(page_path.as_uri())
            await page.wait_for_timeout(4000)
            canvas = await page.locator("canvas").first.screenshot()
            await browser.close()
            return errors, canvas

    errors, canvas = asyncio.run(session())
    assert errors == []
    img = np.asarray(Image.open(io.BytesIO(canvas)).convert("RGB")).astype(int)
    background = np.median(img.reshape(-1, 3), axis=0)
    assert (np.abs(img - background).sum(axis=2) > 40).mean() > 0.02
