"""The class votes in Debian's Chromium (issue 40, item 6): `serve --lesson coupled_gains --token ...` at 1366x768,
one instructor's page and three watchers' pages, each on a loopback address of its own (127.0.0.2-4, as three
machines of the class). Each watching page shows the step's question with its choices and the Predict buttons and
none of the lab's controls (no Back, Again, Next, Run the step, Controller, ...); the instructor's page shows them
once it has taken over with the token. The watchers vote (one changes its mind), the instructor's page reads the
tally from its own DOM, runs the step, reveals: every page shows the tally beside the measured answer. Screenshots
of a watcher's Predict and of the reveal are kept (test-artifacts/, and /tmp/shots/vote/ to look at). Needs
/usr/bin/chromium (CI installs it)."""

import asyncio
import os
import shutil
from pathlib import Path

import pytest

from opspace_lab.lessons import LESSONS, get_lesson
from opspace_lab.lessons.live import syllabus
from tests.support import free_port, shows, until

pytestmark = pytest.mark.browser  # run alone, after the rest (pyproject.toml: markers)

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
        "--disable-sync", "--no-first-run", "--enable-unsafe-swiftshader"]
TIMEOUT_MS = 180_000
TOKEN = "lecture-7-token"
ARTIFACTS = Path(__file__).resolve().parent.parent / "test-artifacts"
SHOTS = Path(os.environ.get("OPSPACE_LAB_SHOTS", "/tmp/shots/vote"))

if not (shutil.which(CHROMIUM) and __import__("importlib").util.find_spec("playwright")):
    if os.environ.get("OPSPACE_LAB_REQUIRE_BROWSER"):
        raise RuntimeError(f"the browser tests need {CHROMIUM} and playwright")
    pytest.skip(f"no {CHROMIUM} or playwright here (CI installs both)", allow_module_level=True)

TEXT = "() => document.body.innerText"
VISIBLE = """name => [...document.querySelectorAll('button')].some(b => b.innerText.trim() === name
                                                                   && b.offsetParent !== null)"""


def _save(png: bytes, name: str) -> None:
    for folder in (ARTIFACTS, SHOTS):
        folder.mkdir(parents=True, exist_ok=True)
        (folder / name).write_bytes(png)


def test_watchers_predict_in_chromium_and_the_instructor_reads_the_tally_runs_and_reveals(tmp_path):
    from playwright.async_api import async_playwright

    from opspace_lab.server import serve, shutdown

    lesson = get_lesson("coupled_gains")
    step = lesson.steps[0]
    port = free_port()
    watchers_at = [f"http://127.0.0.{k}:{port}" for k in (2, 3, 4)]
    app, lab, server = serve("0.0.0.0", port, recordings=tmp_path, block=False, token=TOKEN,
                             syllabus=syllabus(LESSONS, measure=True), lesson=lesson.name, allow_origins=watchers_at)
    errors, seen = [], {}

    async def session():
        async with async_playwright() as p:
            browser = await p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
            pages = []
            for url in [f"http://127.0.0.1:{server.get_port()}", *watchers_at]:
                page = await browser.new_page(viewport={"width": 1366, "height": 768})
                page.set_default_timeout(TIMEOUT_MS)
                page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
                await page.goto(url)
                pages.append(page)
            teacher, *watchers = pages
            for page in pages:  # every page watches at first: the question, its choices, Predict; no controls
                await shows(page, "Predict")
                await shows(page, "A: 2 · B: 4 · C: about the same")
            assert await until(lambda: len(app.votes.pages) == 4 and all(
                p.hidden is not None for p in app.votes.pages.values()), 120)
            await teacher.wait_for_timeout(1000)  # the style applied
            seen["watching"] = [await page.evaluate(VISIBLE, name) for page in pages
                                for name in ("Next", "Again", "Run the step", "B")]
            await teacher.get_by_text("Instructor: drive the lab", exact=True).click()
            field = teacher.get_by_text("Instructor token", exact=True).locator("xpath=following::input[1]")
            await field.fill(TOKEN)
            await teacher.get_by_role("button", name="Drive (instructor)").click()
            await shows(teacher, "This browser drives the lab")
            await shows(teacher, "Class vote")
            await teacher.wait_for_function(VISIBLE, arg="Run the step")
            seen["driving"] = [await teacher.evaluate(VISIBLE, name) for name in ("Next", "Again", "Run the step")]
            for page, letter in zip(watchers, "ABB"):
                await page.get_by_role("button", name=letter, exact=True).click()
                await shows(page, f"Your vote: {letter}")
            await teacher.wait_for_function("document.body.innerText.includes('3 votes: A 1, B 2, C 0')")
            await watchers[0].wait_for_timeout(600)  # past the page's vote interval
            await watchers[0].get_by_role("button", name="C", exact=True).click()  # it changes its vote
            await shows(watchers[0], "Your vote: C")
            await teacher.wait_for_function("document.body.innerText.includes('3 votes: A 0, B 2, C 1')")
            seen["tally"] = await teacher.evaluate(TEXT)
            await watchers[1].wait_for_timeout(1500)
            _save(await watchers[1].screenshot(), "vote_watcher_predict_1366x768.png")
            await teacher.get_by_text("Class vote (open", exact=False).first.scroll_into_view_if_needed()
            await teacher.wait_for_timeout(500)
            _save(await teacher.screenshot(), "vote_instructor_tally_1366x768.png")
            assert lab.t == 0.0 and lab.paused  # held while the class voted
            await teacher.get_by_role("button", name="Run the step", exact=True).click()
            assert await until(lambda: lab.snapshot().status.course.state == "ran", 180)
            for page in watchers:
                await shows(page, step.claims[0].text)
            await teacher.get_by_role("button", name="Reveal the vote and the answer", exact=True).click()
            for page in pages:
                await shows(page, "Measured:")
            seen["revealed"] = [await page.evaluate(TEXT) for page in pages]
            await watchers[1].wait_for_timeout(1500)
            _save(await watchers[1].screenshot(), "vote_reveal_watcher_1366x768.png")
            await browser.close()

    try:
        asyncio.run(session())
    finally:
        shutdown(app, lab, server)
    assert not any(seen["watching"][k] for k in range(len(seen["watching"])) if k % 4 != 3)  # no control shown
    assert all(seen["watching"][k] for k in range(3, len(seen["watching"]), 4))  # Predict's B, on every page
    assert all(seen["driving"])  # shown again once the page drives
    assert "Class vote (open" in seen["tally"] and "3 votes: A 0, B 2, C 1" in seen["tally"]
    for text in seen["revealed"]:
        assert "Predicted" in text and "3 votes: A 0, B 2, C 1" in text and "Measured: B: 4" in text
    assert not [e for e in errors if "Error" in e], errors
    (index,) = tmp_path.glob("*/index.json")
    assert index.exists()
