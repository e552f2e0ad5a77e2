"""A lecture with the lab in Debian's Chromium (issue 25), as one lecture: `serve --controllers all --token`, the
instructor's page (which types the token and drives) at 1366x768 and then resized to 1920x1080, and a watcher's
page at 1366x768, on one server and one browser (each page load of eight arms costs minutes of a loaded two-core
machine's time). Measured on the pages: arm heights and label boxes through the browser's own camera, and the arms'
and labels' colours in those boxes; the plots and the demo's controls on one screen, on both pages; the elbow
plot's line read through a push pressed on the page; a watcher's one-line "You are watching" and its refusal, on
its own page only. Every wait is on a condition (a rendered frame that holds still, a value the page draws, the
lab's state), asserted, never a fixed time. Needs /usr/bin/chromium (CI installs it)."""

import asyncio
import io

import numpy as np
import pytest

from opspace_lab.live import commands
from opspace_lab.record.palette import controller_color
from opspace_lab.server.instructor import FOLDER
from opspace_lab.server.plots import number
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
    _controls,
    _hued,
    _near,
    _palette_counts,
    _plots,
    _poll,
    _readout,
    _software_note,
    _still,
    check_ticks,
)
from tests.support import free_port, until

pytestmark = pytest.mark.browser  # after the rest (pyproject.toml: markers)

TOKEN = "lecture-7"
# A watcher's refusal as its page first shows it (the line for the panel notice's lifetime of wall time, which a
# page rendering at a tenth of its pace may spend before a test's next look): the boxes of its top line saying
# "Refused", of the note over its view, of the status and of the Push button, each when it first appears (a
# MutationObserver)
SHOWN = """names => names.map(n => [...document.querySelectorAll('label, button')].some(e => e.textContent.trim()
    === n && e.offsetParent !== null))"""  # whether each control's label or button is drawn on the page
UNHIDE = """() => [...document.querySelectorAll('style')].filter(s => s.textContent.includes('data-with-border')
    && s.textContent.includes('display: none')).forEach(s => s.remove())"""  # server.watching's style, removed
SEEN = """() => { const box = e => { const r = e.getBoundingClientRect();
    return {x: r.x, y: r.y, width: r.width, height: r.height}; };
  window.__refusal = {};
  const look = () => { const seen = window.__refusal;
    const line = [...document.querySelectorAll('p')].find(e => e.textContent.startsWith('You are watching. Refused'));
    const note = [...document.querySelectorAll('.mantine-Notification-root')]
      .find(e => e.textContent.includes('Refused: you are watching'));
    if (line && !seen.line) { seen.line = box(line);
      seen.push = box([...document.querySelectorAll('button')].find(e => e.textContent.includes('Push the elbow')));
      seen.status = box([...document.querySelectorAll('p')].find(e => e.textContent.startsWith('t = '))); }
    if (note && !seen.note) seen.note = box(note); };
  new MutationObserver(look).observe(document.body, {childList: true, subtree: true, characterData: true}); }"""


@pytest.fixture(scope="module")
def lecture():
    """One lecture in Chromium; what the tests below assert, measured on its pages."""
    from playwright.async_api import async_playwright

    from opspace_lab.server import serve, shutdown

    app, lab, server = serve("127.0.0.1", free_port(), recordings=None, block=False, controllers=["all"],
                             token=TOKEN)
    # paused while the pages load and the instructor takes the token: a paused lab sends the pages no frames (with
    # eight arms, a page on software WebGL draws about one a second and answers a click as slowly)
    lab.post(commands.Pause(True))
    m: dict = {}

    async def session():
        async with async_playwright() as p:
            browser = await p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
            teacher = await browser.new_page(viewport={"width": 1366, "height": 768})
            student = await browser.new_page(viewport={"width": 1366, "height": 768})
            for page in (teacher, student):
                page.set_default_timeout(TIMEOUT_MS)
                await page.goto(f"http://127.0.0.1:{server.get_port()}")
                await page.get_by_text("You are watching", exact=False).first.wait_for(state="visible")
                m.setdefault("notes", []).append(await _software_note(page))
            m["student_id"] = max(app.instructor.fields)  # the later page
            # the instructor opens the folded token folder, types the token, drives
            await teacher.get_by_text(FOLDER, exact=True).click()
            field = teacher.get_by_text("Instructor token", exact=True).locator("xpath=following::input[1]")
            await field.fill(TOKEN)
            await teacher.get_by_role("button", name="Drive (instructor)").click()
            await teacher.get_by_text("This browser drives the lab.").wait_for(state="visible")
            lab.post(commands.Pause(False))
            assert await until(lambda: len(server.get_clients()) == 2 and lab.t > 9.0, WAIT_S)  # a quiet cycle
            lab.post(commands.Pause(True))
            assert await until(lambda: lab.paused, WAIT_S)
            await teacher.get_by_text("paused", exact=False).first.wait_for(state="visible")
            view = (0, 0, PANEL_LEFT[1366], 768)
            held, m["shot_1366"] = await _still(teacher, view)  # the paused pose and the labels, drawn
            assert held, "the paused scene never held still on the instructor's page"
            m["camera_1366"] = next(c for i, c in server.get_clients().items() if i != m["student_id"]).camera
            m["boxes_1366"] = _boxes(lab, app, m["camera_1366"], (1366, 768))
            m["controllers_1366"] = [a.settings.controller for a in lab.arms]
            m["note_1366"] = await _software_note(teacher)
            m["controls_1366"] = await _controls(teacher, "Kp [1/s]")  # the selected arm runs 1: velocity units
            m["plots_1366"] = await _plots(teacher)
            # the watcher's page: one line at the top, the plots and the demo's controls on its screen
            m["w_note"] = await student.get_by_text("You are watching", exact=False).first.bounding_box()
            m["w_status"] = await student.get_by_text("t = ", exact=False).first.bounding_box()
            m["w_controls"] = await student.evaluate(SHOWN, ["Controller", "Task", "Preset", PUSH])  # (issue 40)
            m["w_plots"] = await _plots(student)
            m["w_field"] = await student.get_by_text("Instructor token", exact=True).is_visible()
            lab.post(commands.Pause(False))
            await student.evaluate(SEEN)  # what the page shows of the refusal, as it first shows it
            await student.evaluate(UNHIDE)  # a curious student removes the page's hiding style (issue 40)
            await student.get_by_role("button", name=PUSH).click()  # a watcher's push: refused, on its page
            seen = await (await student.wait_for_function("window.__refusal.line && window.__refusal.note && "
                                                          "window.__refusal", polling=250)).json_value()
            m["w_refused"], m["w_toast"], m["w_push_after"] = seen["line"], seen["note"], seen["push"]
            m["w_status_running"] = seen["status"]
            m["w_shot"] = await student.screenshot()
            m["on_teacher"] = await teacher.get_by_text("Refused", exact=False).count()
            m["pushed_by_watcher"] = any(arm.runner.push is not None for arm in lab.arms)
            assert await until(lambda: m["student_id"] not in app._toasts, WAIT_S)  # its lifetime on the server
            back = student.get_by_text("You are watching: the instructor drives the lab.", exact=True)
            await back.wait_for(state="visible")  # the line says "watching" again, after it
            await student.close()  # all its page is asked is measured: the instructor's page alone from here on
            # the instructor's push, read in the elbow plot as the page draws it
            await teacher.get_by_role("button", name=PUSH).click()
            assert await until(lambda: any(a.runner.push is not None and a.runner.t > a.runner.push.start + 3.0
                                           for a in lab.arms), WAIT_S)
            m["t_push"] = t_push = lab.arms[4].runner.push.start
            held, drawn = await _poll(teacher, lambda d: any(
                title.startswith("elbow") and len(x[0]) and x[0][-1] > t_push + 3.0 for title, x, _ in d))
            assert held, "the elbow plot never drew 3 s past the push"
            m["elbow"] = next(x for title, x, _ in drawn if title.startswith("elbow"))
            m["truth"] = 1000 * lab.snapshot().arms[4].history.elbow_displacement.max()  # the lab's own samples
            # the push's readout on the page once its peaks are final, and the y ticks drawn then
            assert await until(lambda: all(s.history.push is not None and s.history.push.done
                                           for s in lab.snapshot().arms), WAIT_S)
            m["peaks"] = [(s.status.controller, s.history.push) for s in lab.snapshot().arms]
            m["readout"] = await _readout(teacher, m["peaks"])
            m["readout_box"] = await teacher.locator(".opspace-readout").bounding_box()
            m["ticks"] = await teacher.evaluate(TICKS)
            m["controls_push"] = await _controls(teacher, "Kp [1/s]")
            m["shot_push"] = await teacher.screenshot()
            # a switch on the page (arm 1 to 6: its lines renamed): every plot goes on showing its newest samples
            await teacher.get_by_label("Controller", exact=True).click()
            await teacher.get_by_role("option", name="6: gauss").click()
            assert await until(lambda: lab.arms[0].settings.controller == 6, WAIT_S)
            t_switch = lab.t
            held, drawn = await _poll(teacher, lambda d: len([x for _, x, _ in d if len(x[0])]) == 2 and all(
                x[0][-1] > t_switch + 1.0 for _, x, _ in d if len(x[0])))
            assert held, "the plots never drew 1 s past the switch"
            m["ranges"] = [(x[0][-1], r) for _, x, r in drawn if len(x[0])]
            # the same page on a 1920x1080 screen
            await teacher.set_viewport_size({"width": 1920, "height": 1080})
            lab.post(commands.Pause(True))
            assert await until(lambda: lab.paused and any(
                c.camera.image_width == 1920 for c in server.get_clients().values()), WAIT_S)
            held, m["shot_1920"] = await _still(teacher, (0, 0, PANEL_LEFT[1920], 1080))
            assert held, "the paused scene never held still at 1920x1080"
            m["camera_1920"] = next(c for i, c in server.get_clients().items() if i != m["student_id"]).camera
            m["boxes_1920"] = _boxes(lab, app, m["camera_1920"], (1920, 1080))
            m["controllers_1920"] = [a.settings.controller for a in lab.arms]  # arm 1 runs 6 now: 6's colour
            m["note_1920"] = await _software_note(teacher)
            m["controls_1920"] = await _controls(teacher, "Kp [1/s²]")  # arm 1 now runs 6
            m["plots_1920"] = await _plots(teacher)
            await browser.close()

    try:
        asyncio.run(session())
    finally:
        shutdown(app, lab, server)
    ARTIFACTS.mkdir(exist_ok=True)
    for name in ("shot_1366", "shot_1920", "w_shot", "shot_push"):
        if name in m:
            (ARTIFACTS / f"classroom_{name}.png").write_bytes(m[name])
    return m


@pytest.mark.parametrize("size", [(1366, 768), (1920, 1080)], ids=["1366x768", "1920x1080"])
def test_eight_arms_read_at_a_distance_with_the_plots_and_controls_on_one_screen(lecture, size):
    """serve --controllers all on the instructor's page: every arm at least 150 px tall and inside the view left of
    the panel, its links drawn in its controller's tint; every label box at least 20 px tall, centred over its own
    arm, inside the view, overlapping no other, drawn in its controller's colour (at 1920 arm 1 runs 6 and is
    drawn in 6's colour) more than in any other controller's; viser's software-WebGL note over no label; the plots
    and the demo's controls (controller, task, preset, the realistic preset, Kp, Kd, the push) inside the window
    together."""
    from PIL import Image

    width, height = size
    img = np.asarray(Image.open(io.BytesIO(lecture[f"shot_{width}"])).convert("RGB"))
    arms, labels = lecture[f"boxes_{width}"]
    right = PANEL_LEFT[width]
    controllers = lecture[f"controllers_{width}"]
    assert controllers == ([1, 2, 3, 4, 5, 6, 7, 8] if width == 1366 else [6, 2, 3, 4, 5, 6, 7, 8])
    for i, (x0, y0, x1, y1) in enumerate(arms):
        assert y1 - y0 >= 150, (i, y1 - y0)
        assert 0 <= x0 and x1 <= right and 0 <= y0 and y1 <= height, (i, (x0, y0, x1, y1))
        assert _hued(img, tint(controllers[i]), (x0, y0, x1, y1)) > 150, i  # its links in its controller's tint
    for i, (x0, y0, x1, y1) in enumerate(labels):
        assert y1 - y0 >= 20 and 0 <= x0 and x1 <= right and 0 <= y0, (i, (x0, y0, x1, y1))
        a = arms[i]
        assert abs((x0 + x1) / 2 - (a[0] + a[2]) / 2) < 0.1 * (a[2] - a[0]), i  # over its own arm
        assert a[1] > y1 - 0.05 * (y1 - y0)  # above its arm
        # its card (text and border) in its controller's colour, unlit: its pixels nearest that colour's blend with
        # white (the card's edges blend with white as the picture is filtered, which an exact-colour count within
        # 40 missed: 90 of 100 pixels once), over 200 and 4x any other controller's (measured at 1366x768: 581-1801
        # against at most 118), and of that very colour too
        counts = _palette_counts(img, (x0, y0, x1, y1))
        own = counts[controllers[i]]
        assert own > 200 and all(own > 4 * n for k, n in counts.items() if k != controllers[i]), (i, counts)
        assert _near(img, controller_color(controllers[i]), (x0, y0, x1, y1), tol=60) > 50, i
        for j in range(i):
            b = labels[j]
            assert x1 <= b[0] or b[2] <= x0 or y1 <= b[1] or b[3] <= y0, (i, j)  # never over another
        note = lecture[f"note_{width}"]
        assert note is not None  # headless Chromium renders in software: viser's note is on the page
        nx0, ny0, nx1, ny1 = note["x"], note["y"], note["x"] + note["width"], note["y"] + note["height"]
        assert nx1 <= x0 or x1 <= nx0 or ny1 <= y0 or y1 <= ny0, (i, note)  # over no label
    for name, box in lecture[f"controls_{width}"].items():
        assert box is not None and box["y"] + box["height"] <= height and box["x"] >= right, (name, box)
    shown = [b for b in lecture[f"plots_{width}"] if b is not None and b["height"] > 0]
    assert len(shown) == 2 and all(b["y"] + b["height"] <= height for b in shown), shown


def test_a_push_pressed_on_the_page_shows_in_the_elbow_plot_and_a_switch_keeps_the_plots_current(lecture):
    """After the push pressed on the instructor's page, the elbow plot's line for controller 5, as the page draws
    it, reads at least 5 mm and 5x its largest value before the push (0: nothing pushed it), and the lab's own
    peak; after a switch on the page, each plot's x range still holds its newest sample."""
    elbow, t_push = lecture["elbow"], lecture["t_push"]
    t, five = np.asarray(elbow[0]), np.asarray(elbow[5])  # the plot's time and controller 5's line, as drawn
    before, after = five[t < t_push], five[(t >= t_push) & (t < t_push + 3.0)]
    assert len(before) > 30 and len(after) > 30
    assert after.max() >= 5.0 and after.max() >= 5 * before.max(), (before.max(), after.max())
    assert after.max() == pytest.approx(lecture["truth"], abs=0.01)  # the lab's own samples, drawn
    ranges = lecture["ranges"]
    assert len(ranges) == 2 and all(lo <= t <= hi + 0.5 and hi - lo > 5.0 for t, (lo, hi) in ranges), ranges


def test_a_watcher_sees_one_line_that_it_watches_its_refusal_there_and_the_demo_on_one_screen(lecture):
    """At 1366x768 with eight arms, a watcher's page: "You are watching" in one line at the top of its panel, above
    the status; the plots inside its window and none of the lab's controls (issue 40: hidden on a watching page;
    the token field folded below); with the hiding style removed by hand, its press of Push is refused, said in
    that line and over its view on the same screen
    (nothing scrolled), over no arm's label, on its page only, pushes nothing, and the line says "watching" again after the refusal's
    lifetime."""
    note, status = lecture["w_note"], lecture["w_status"]
    assert note["y"] < status["y"] and note["height"] < 30, note  # one line, above the status and the plots
    assert lecture["w_controls"] == [False] * 4, lecture["w_controls"]  # none shown (issue 40)
    shown = [b for b in lecture["w_plots"] if b is not None and b["height"] > 0]
    assert len(shown) == 2 and all(status["y"] < b["y"] and b["y"] + b["height"] <= 768 for b in shown), shown
    assert not lecture["w_field"]  # folded: not in the way
    refused, toast, push = lecture["w_refused"], lecture["w_toast"], lecture["w_push_after"]
    assert refused["y"] + refused["height"] <= push["y"] and push["y"] + push["height"] <= 768, (refused, push)
    # the refusal's line and the button pressed on one screen; the status, running now (and saying how fast, or
    # that it is behind), as tall as it was paused: two lines whatever it says (the speed message of a busy machine
    # made it four, and the button pressed went below the fold)
    running = lecture["w_status_running"]
    assert abs(running["height"] - status["height"]) < 1 and 30 < status["height"] < 50, (status, running)
    assert 0 <= refused["y"] < status["y"] and refused["y"] + refused["height"] <= status["y"] + 30, refused
    assert 0 <= toast["y"] and toast["y"] + toast["height"] <= 768 and toast["x"] + toast["width"] <= PANEL_LEFT[1366]
    for x0, y0, x1, y1 in lecture["boxes_1366"][1]:  # the note covers no arm's label (it sat over arm 1's)
        assert toast["x"] + toast["width"] <= x0 or x1 <= toast["x"] or toast["y"] + toast["height"] <= y0 or (
            y1 <= toast["y"]), (toast, (x0, y0, x1, y1))
    assert lecture["on_teacher"] == 0 and not lecture["pushed_by_watcher"]


def test_after_a_push_each_plot_reads_its_top_with_its_unit_and_a_readout_holds_each_arms_peaks(lecture):
    """After the push on the instructor's page at 1366x768: each shown plot's y axis as uPlot drew it numbered
    from "0" and labelled with its unit, its range at least the plot's span (hand 1 mm, elbow 5 mm); the
    readout under the plots reads every arm's peak hand error and elbow displacement as the lab measured them
    (the fixture waits for them on the page), inside the panel with the demo's controls still on the screen;
    viser's software-WebGL note, on both pages at load, over no arm's label."""
    check_ticks(lecture["ticks"])
    peaks = lecture["peaks"]
    assert [c for c, _ in peaks] == [6, 2, 3, 4, 5, 6, 7, 8] or [c for c, _ in peaks] == list(range(1, 9))
    text = lecture["readout"]
    assert f"t = {max(p.t for _, p in peaks):.1f} s" in text
    assert all(f"{number(1000 * p.hand)} / {number(1000 * p.elbow)}" in text for _, p in peaks), text
    box = lecture["readout_box"]
    assert box["x"] >= PANEL_LEFT[1366] and box["y"] + box["height"] <= 768, box
    for name, b in lecture["controls_push"].items():
        assert b is not None and b["y"] + b["height"] <= 768, (name, b)
    _, labels = lecture["boxes_1366"]
    notes = lecture["notes"]
    assert len(notes) == 2 and all(n is not None for n in notes), notes
    for n in notes:
        for x0, y0, x1, y1 in labels:
            assert n["x"] + n["width"] <= x0 or x1 <= n["x"] or n["y"] + n["height"] <= y0 or y1 <= n["y"], n
