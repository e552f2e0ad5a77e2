"""A lesson taught in Debian's Chromium (issue 26, item 3): `serve --lesson model_error` at 1366x768, two pages.
The step's question and what to look at are on both pages, on screen with the Lesson controls, the step held at
its start until Run the step (then what the class should see); Next on one page moves both to the next step, the lab to that step's arms (five, then four: the scene,
the arm menu and the plots follow without an error in either page's console), and each step is its own
recording segments, named after the lesson and the step. Needs /usr/bin/chromium (CI installs it)."""

import asyncio
import json
import os
import shutil
from pathlib import Path

import pytest

from opspace_lab.lessons import LESSONS, get_lesson
from opspace_lab.lessons.live import syllabus
from opspace_lab.live import commands
from opspace_lab.server._viser_compat import handle_uuid
from tests.support import free_port, shows, until

pytestmark = pytest.mark.browser  # run alone, after the rest (pyproject.toml: markers)

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
        "--disable-sync", "--no-first-run", "--enable-unsafe-swiftshader"]
TIMEOUT_MS = 180_000
ARTIFACTS = Path(__file__).resolve().parent.parent / "test-artifacts"

if not (shutil.which(CHROMIUM) and __import__("importlib").util.find_spec("playwright")):
    if os.environ.get("OPSPACE_LAB_REQUIRE_BROWSER"):
        raise RuntimeError(f"the browser tests need {CHROMIUM} and playwright")
    pytest.skip(f"no {CHROMIUM} or playwright here (CI installs both)", allow_module_level=True)

PANEL_TEXT = "() => document.body.innerText"


def test_a_lesson_steps_through_on_every_page_and_each_step_is_its_own_segments(tmp_path):
    from playwright.async_api import async_playwright

    from opspace_lab.server import serve, shutdown

    lesson = get_lesson("model_error")
    app, lab, server = serve("127.0.0.1", free_port(), recordings=tmp_path, block=False,
                             syllabus=syllabus(LESSONS), lesson=lesson.name)
    errors, seen = [], {}
    lab.post(commands.Pause(True))  # while the pages load: a paused lab sends them no frames (server.app)

    async def session():
        async with async_playwright() as p:
            browser = await p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
            pages = [await browser.new_page(viewport={"width": 1366, "height": 768}) for _ in range(2)]
            for page in pages:
                page.set_default_timeout(TIMEOUT_MS)
                page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
                await page.goto(f"http://127.0.0.1:{server.get_port()}")
            teacher, student = pages
            for i, step in enumerate(lesson.steps):
                if i:
                    await teacher.get_by_role("button", name="Next", exact=True).click()
                    assert await until(lambda: lab.snapshot().status.course.step == i + 1, 120)
                for page in pages:
                    await shows(page, f"step {i + 1} of {len(lesson.steps)}")
                    await shows(page, step.question)
                    await shows(page, "held at its start")  # the step waits for the class (issue 40)
                    assert step.claims[0].text not in await page.evaluate(PANEL_TEXT)  # predicted first
                assert lab.t == 0.0 and lab.paused
                await teacher.get_by_role("button", name="Run the step", exact=True).click()
                assert await until(lambda: len(app.scenes) == len(step.controllers) and lab.t > 1.0, 120)
                for page in pages:
                    await shows(page, step.claims[0].text)  # what the class should see, once it runs
                question = await student.get_by_text(step.question, exact=False).first.bounding_box()
                nxt = await teacher.get_by_role("button", name="Next", exact=True).bounding_box()
                seen[i] = (question, nxt, len(lab.arms), len(app.gate.controls[handle_uuid(app.arm)][0].options))
                lab.post(commands.Pause(True))  # paused again for the next step's pages (five arms running on
                assert await until(lambda: lab.paused, 120)  # software WebGL draw about a frame a second)
            await teacher.wait_for_timeout(1500)
            ARTIFACTS.mkdir(exist_ok=True)
            await student.screenshot(path=str(ARTIFACTS / "lesson_model_error_step3.png"))
            await browser.close()

    try:
        asyncio.run(session())
    finally:
        shutdown(app, lab, server)
    for i, step in enumerate(lesson.steps):
        question, nxt, arms, menu = seen[i]
        assert question["y"] + question["height"] <= 768 and question["x"] >= 966  # in the panel, on screen
        assert nxt["y"] + nxt["height"] <= 768  # the teacher's Next on the same screen
        assert arms == menu == len(step.controllers)  # 5, 5, 4 arms: the lab, and the page's arm menu
    assert [len(s.controllers) for s in lesson.steps] == [5, 5, 4]
    assert not [e for e in errors if "non-existent" in e or "Error" in e], errors
    (index,) = tmp_path.glob("*/index.json")
    files = [s["file"] for s in json.loads(index.read_text())["segments"]]
    for k, step in enumerate(lesson.steps, start=1):
        mine = [f for f in files if f"_model_error_s{k}_" in f]
        assert len(mine) >= len(step.controllers), (k, files)
    assert all("_model_error_s" in f for f in files)  # nothing recorded outside the lesson's steps
