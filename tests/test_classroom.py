"""A lecture with the lab (issue 25), on the lab's side: eight arms laid out to be read at a distance, a drag that
pulls 0.2 N a pixel in every view, a pulled arm shown as pulled (never reset), a reset arm's plot history started over,
the page's words (units, the preset and what to expect, one speed message). The browser's side, measured in
Chromium at 1366x768 and 1920x1080, is in tests/test_classroom_browser.py."""

import math

import numpy as np
import pytest

import opspace_lab as osl
from opspace_lab.live import commands
from opspace_lab.server import layout
from opspace_lab.live.drags import far_text
from opspace_lab.server.pointer import DEFAULT_STIFFNESS, M_PER_PX, N_PER_PX, drag_scale, pixel_size, scaled_pointer
from opspace_lab.live.lab import Lab
from opspace_lab.server.labels import MAX_WIDTH, card, label_text
from opspace_lab.server.panel import expectation, gain_label
from opspace_lab.live.pacing import SPEED_HINT, STATUS_LINE_CHARS, Pacing
from tests.support import Clock, tick


def _px_per_m(n: int, height: int = 768) -> float:
    """Pixels per metre at the arms' plane from the camera at load (viser's 75 deg vertical field of view)."""
    position, look = layout.camera(n)
    d = np.linalg.norm(np.subtract(position, look))
    return height / (2 * d * math.tan(math.radians(layout.FOV) / 2))


def test_eight_arms_stand_in_two_rows_of_four_each_over_150_px_and_inside_the_view():
    """Rows of four, arm 1 on the left (+x) of the top row, arm 5 under it; each arm (1.35 m, pedestal foot to
    shoulder) over 150 px tall at 1366x768, the box of arms and labels inside the window left of the panel."""
    o = layout.offsets(8)
    assert len({tuple(x) for x in o}) == 8 and len(set(o[:, 2])) == 2
    assert o[0, 0] > o[1, 0] > o[2, 0] > o[3, 0] and o[0, 2] > o[4, 2] and o[0, 0] == o[4, 0]
    k = _px_per_m(8)
    assert (layout.ARM_Z[1] - layout.ARM_Z[0]) * k > 150
    (x0, z0), (x1, z1) = layout.bounds(8)
    position, look = layout.camera(8)
    d = position[1] - look[1]
    half_h = d * math.tan(math.radians(layout.FOV) / 2)
    half_w = half_h * layout.ASPECT
    assert look[2] - half_h < z0 and z1 < look[2] + half_h
    left, right = look[0] + half_w, look[0] + half_w - 2 * half_w * (1 - layout.PANEL)  # +x is the view's left
    assert x1 < left and x0 > right


def test_labels_are_one_numbering_in_the_arms_colour_never_wider_than_an_arms_spacing():
    assert label_text(5) == "5 simplified accel" and label_text(1) == "1 velocity integrated"
    img = card((label_text(8),), (127, 127, 127))
    ink = (img[..., 3] == 255) & np.all(img[..., :3] == (127, 127, 127), axis=-1)
    assert ink.mean() > 0.05  # the text and border are drawn in the arm's colour
    assert MAX_WIDTH < layout.SPACING


@pytest.mark.parametrize("arms", [1, 8])
@pytest.mark.parametrize("height", [768, 1080])
def test_a_pixel_of_drag_is_two_thirds_of_a_millimetre_of_spring_in_every_view(arms, height):
    """A 50 x 30 px drag from the camera at load (one arm close, eight far), on a 768 or 1080 px tall window: its
    pointer moves 58.3 px x the pixel's size at the grabbed point (2.5 mm a pixel in the eight-arm view at 768);
    scaled (pointer.drag_scale) the spring's end moves 58.3 x 2/3 mm = 38.9 mm, 11.7 N at 300 N/m, whatever the
    view: a pixel is N_PER_PX = 0.2 N."""
    position, look = layout.camera(arms)
    grab = np.asarray(look, float) + (0.0, 0.25, 0.0)  # a link between the task plane and the camera
    size = pixel_size(position, grab, math.radians(layout.FOV), height)
    if arms == 8 and height == 768:
        assert size == pytest.approx(1 / _px_per_m(8), rel=0.1) and size > 2e-3  # a far view: big pixels
    move = np.array([50.0, 0.0, 30.0]) * size  # on the screen's plane at the grab
    end = scaled_pointer(grab, grab + move, drag_scale(position, grab, math.radians(layout.FOV), height))
    stretch = np.linalg.norm(np.subtract(end, grab))
    assert stretch == pytest.approx(math.hypot(50, 30) * M_PER_PX, rel=1e-9)
    assert DEFAULT_STIFFNESS * stretch == pytest.approx(math.hypot(50, 30) * N_PER_PX) and N_PER_PX == pytest.approx(0.2)
    with pytest.raises(ValueError, match="height"):
        pixel_size(position, grab, math.radians(layout.FOV), 0)


def test_an_arm_pulled_far_is_shown_so_and_not_reset():
    """A drag that takes the hand over 0.5 m from its target (before: a divergence, and a reset): no reset, no
    notice; the arm's status says "pulled far"; released, it comes back and the mark goes."""
    lab = Lab(osl.load_robot(), (5,), recordings=None, clock=Clock())
    lab.arms[0].settings.drag_stiffness, lab.arms[0].settings.drag_max_force = 1000.0, 200.0
    lab.tick(108)
    sim = lab.arm.runner.sim
    grab = sim.data.xpos[sim.model.body("R_WAA").id].copy()
    lab.post(commands.DragStart(1, "R_WAA", tuple(grab), tuple(grab + np.array([0.0, -0.5, -1.0])), 0))
    far, errors = [], []
    for _ in range(20):
        lab.tick(108)
        far.append(lab.snapshot().arms[0].status.far)
        errors.append(np.linalg.norm(lab.arm.runner.target(lab.t).p - sim.hand_position()))
    assert max(errors) > 0.5, errors  # beyond the batch runs' divergence limit (run.runner.MAX_TASK_ERROR)
    assert lab.arm.runs == 1 and not lab.messages, list(lab.messages)
    assert all(f.startswith("pulled far") for f in far[2:]), far
    lab.post(commands.DragEnd(1))
    for _ in range(40):
        lab.tick(108)
    assert lab.snapshot().arms[0].status.far is None and lab.arm.runs == 1
    assert far_text(0.3, False) is None and far_text(0.6, False).startswith("far from its target")


def test_a_reset_arms_history_starts_over_and_the_plots_draw_nothing_before_it(monkeypatch):
    """After one arm's reset its history begins at the reset, and the plots' lines start there for every arm
    (no value held flat over the time before it); after a rebuild (the clock back at 0) the plots are made anew:
    the old ones hidden at once, removed RETIRE_AFTER later (a lagging page still has them)."""
    from opspace_lab.server import plots as plots_module
    from opspace_lab.server.plots import RETIRE_AFTER, LivePlots

    lab = Lab(osl.load_robot(), (5, 6), recordings=None, clock=Clock())
    for _ in range(60):
        lab.tick(36)
    arm = lab.arms[1]
    arm.new_run("reset after divergence", at=((arm.runner.k + 1) * arm.runner.sim.dt, arm.runner.task_start))
    for _ in range(30):
        lab.tick(36)
    snaps = lab.snapshot().arms
    start = snaps[1].history.t[0]
    assert start > 1.9 and snaps[0].history.t[0] < 0.1

    class Plot:
        visible, data, series, removed = True, None, (), False

        def __init__(self, order, title):
            self.order, self.title = order, title

        def remove(self):
            self.removed = True

    class Gui:
        def add_html(self, _):
            return None

        def add_uplot(self, order=None, title=None, **_):
            return Plot(order if order is not None else 7.0, title)

    plots = LivePlots(Gui(), 2, (5, 6))
    plots.draw(snaps)
    t = plots.plots[0].data[0]
    assert t[0] >= start and len(t) > 20
    np.testing.assert_allclose(plots.plots[0].data[2], 1000 * np.interp(t, snaps[1].history.t,
                                                                        snaps[1].history.position_error))
    first = list(plots.plots)
    lab.post(commands.SetPreset("sarcos"))  # a rebuild: the clock starts over at 0
    for _ in range(5):
        lab.tick(36)
    plots.draw(lab.snapshot().arms)  # made anew in their places (viser's client loses a plot whose time goes back)
    assert all(not p.visible and not p.removed for p in first)
    assert all(p.order == 7.0 and not p.removed for p in plots.plots)
    assert plots.plots[0].data[0][-1] < 1.0
    later = plots_module.time.monotonic() + RETIRE_AFTER + 1.0
    monkeypatch.setattr(plots_module.time, "monotonic", lambda: later)
    plots.draw(lab.snapshot().arms)
    assert all(p.removed for p in first) and not any(p.removed for p in plots.plots)


def test_the_page_names_units_the_preset_and_one_speed_message_with_a_hint():
    assert gain_label("Kp", 1) == "Kp [1/s]" and gain_label("Kp", 6) == "Kp [1/s²]"
    assert gain_label("Kd", 5) == "Kd [1/s]" and gain_label("alpha", 5) == "alpha [N m/rad]"
    ideal = expectation("ideal")
    assert "excellently" in ideal and "eq. (48)" in ideal and "sarcos" in ideal
    assert "sarcos" in expectation("sarcos")
    p = Pacing(8, 0.0)
    p.rtf, p.scene_rate = 0.95, 10.0  # behind, and the view sent less often: one message, the clock's
    text = p.status(1.0, False, False, 0)
    assert text.count("**") == 2 and "Behind (0.95 of 1x)" in text and "3D view" not in text and SPEED_HINT in text
    p.rtf = 1.0
    assert "3D view at 10 Hz" in p.status(1.0, False, False, 0) and "**" not in p.status(1.0, False, False, 0)
    p.scene_rate = p.max_rate
    assert "kept 1.00; 3D view 15 Hz" in p.status(1.0, False, False, 0)


def test_the_status_is_two_lines_of_the_panel_whatever_it_says():
    """Every state the status can say, at its longest (16 arms, t = 9999.9 s, 99999 saturated steps, dragging, a
    slowed clock at 0.15x or a user's 0.35x): two lines, each at most STATUS_LINE_CHARS shown, so that the plots and
    the demo's controls under it do not move when the lab falls behind (tests/test_classroom_browser.py measures
    them on one screen with the lab paused, when it says the most it says there)."""
    seen = set()
    for asked, speed, slowed, rtf, rate in [(1.0, 1.0, False, 1.0, 15.0), (0.35, 0.35, False, 0.999, 15.0),
                                            (1.0, 1.0, False, 0.973, 15.0), (1.0, 1.0, False, 1.0, 8.0),
                                            (1.0, 0.15, True, 0.41, 8.0), (0.35, 0.15, True, 1.0, 15.0)]:
        p = Pacing(16, 0.0)
        p.asked, p.speed, p.slowed, p.rtf, p.scene_rate = asked, speed, slowed, rtf, rate
        for paused in (False, True):
            text = p.status(9999.94, paused, True, 99999)
            lines = text.split("  \n")
            assert len(lines) == 2 and "\n" not in "".join(lines), text
            for line in lines:
                assert len(line.replace("**", "")) <= STATUS_LINE_CHARS, (line, len(line.replace("**", "")))
            seen.add(lines[1].split(" ")[0])
    assert seen == {"Clock", "**Behind", "3D", "**Clock", "Paused;"}, seen  # every kind of second line was tried


def test_version_and_a_serve_controller_refused_with_the_flag_it_takes(capsys):
    from importlib.metadata import version

    from opspace_lab.cli import main

    with pytest.raises(SystemExit) as done:
        main(["--version"])
    assert done.value.code == 0 and capsys.readouterr().out.strip() == f"opspace-lab {version('opspace-lab')}"
    with pytest.raises(SystemExit) as done:
        main(["serve", "--controller", "6"])  # argparse alone would take it for --controllers 6
    err = capsys.readouterr().err
    assert done.value.code == 2 and "serve takes --controllers" in err and "--controllers 6" in err


def test_a_busy_port_says_which_port_the_lab_took(capsys):
    import socket

    from opspace_lab.server import serve, shutdown
    from tests.support import free_port

    port = free_port()
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", port))
        busy.listen()
        app, lab, server = serve("127.0.0.1", port, recordings=None, block=False)
        try:
            took = server.get_port()
        finally:
            shutdown(app, lab, server)
    assert took != port
    assert f"port {port} is busy: the lab took port {took}" in capsys.readouterr().out


def test_compare_of_an_eight_arm_session_has_short_labels_every_segment_and_its_pushes_marked(tmp_path):
    """A live session of eight arms (a push, a mirrored drag, a switch on arm 8: nine segments): compare names
    each line briefly ("c6 a8" where two share a controller), every segment has its line, the push and the drag
    are marks at their times, and the error plot's range (y_top) holds the drag's peak."""
    from opspace_lab.record.compare import compare, short_labels, y_top
    from opspace_lab.record.reader import NORM, read_recording
    from tests.support import merged_series

    clock = Clock()
    lab = Lab(osl.load_robot(), "all", recordings=tmp_path, clock=clock)

    def run(seconds):
        tick(lab, clock, seconds)

    run(1.5)
    lab.post(commands.Push(arm=commands.EVERY_ARM))
    run(1.0)
    sim = lab.arms[0].runner.sim
    grab = sim.data.xpos[sim.model.body("R_WR").id].copy()
    lab.post(commands.DragStart(1, "R_WR", tuple(grab), tuple(grab + np.array([0.05, 0.0, 0.06])), 0))
    run(0.5)
    lab.post(commands.DragEnd(1))
    run(0.5)
    lab.post(commands.SelectArm(7))
    lab.post(commands.SetController(6, arm=7))
    run(0.5)
    lab.stop()
    files = sorted(lab.session.dir.glob("*.rrd"))
    assert len(files) == 9
    heads = [read_recording(f, entities=(), views=False) for f in files]
    labels = short_labels([h.settings for h in heads])
    assert labels == ["c1", "c2", "c3", "c4", "c5", "c6 a6", "c7", "c8", "c6 a8"]
    out = tmp_path / "m.rrd"
    compare([lab.session.dir], out)
    series, styles = merged_series(out)
    assert [styles[f"/position_error/run{i:02d}"][0] for i in range(9)] == labels
    assert np.allclose(series["/position_error/push"][0], [1.5]) and np.allclose(series["/position_error/drag"][0], [2.5])
    drag = max(1e3 * read_recording(f, entities=("/errors/position",), norms_only=True)
               .series["/errors/position"][1][:, NORM].max() for f in files)
    assert drag <= y_top(files, heads) <= 1.2 * drag


def test_a_watchers_refusal_is_said_in_its_one_line_and_over_its_view_for_the_notices_lifetime():
    """With a token, a watcher's press of Push: its top line (one line, "You are watching: ...") says what was
    refused, on its page only; the note over its view closes on the page's own clock after the panel notice's
    lifetime (from when the page shows it: a busy page shows it late, so the server does not take it away); once
    the server's lifetime has passed the line says "You are watching" again; nothing was pushed."""
    from opspace_lab.server import serve, shutdown
    from opspace_lab.server._viser_compat import handle_uuid
    from opspace_lab.server.app import PANEL_NOTICE_LIFETIME
    from opspace_lab.server.instructor import FOLDER
    from opspace_lab.server.panel import WATCHING
    from tests.conftest import wait_for
    from tests.support import Client, free_port

    app, lab, server = serve("127.0.0.1", free_port(), recordings=None, block=False, controllers=["5", "6"],
                             token="lecture-7")
    try:
        watcher = Client(server.get_port(), keep=True)
        assert wait_for(lambda: len(app.instructor.fields) == 1)
        cid = next(iter(app.instructor.fields))
        field, button, note = app.instructor.fields[cid]
        folder = app.instructor.folders[cid]
        assert note.content == WATCHING and folder.label == FOLDER and not folder.expand_by_default
        assert note.order < app.status.order and app.expect.order - 1 < folder.order < app.expect.order
        watcher.send({"type": "GuiUpdateMessage", "uuid": handle_uuid(app.push), "updates": {"value": True}})
        assert wait_for(lambda: "Refused" in note.content)
        assert note.content.startswith("**You are watching. Refused:** Push the elbow") and "Refused" not in (
            app.notice.content)
        assert wait_for(lambda: any(m.get("type") == "NotificationShowMessage" for m in watcher.received))
        shown = [m for m in watcher.received if m.get("type") == "NotificationShowMessage"]
        assert len(shown) == 1 and shown[0]["props"]["auto_close_seconds"] == PANEL_NOTICE_LIFETIME
        assert wait_for(lambda: note.content == WATCHING, 3 * PANEL_NOTICE_LIFETIME)  # the line, after its life
        assert not any(m.get("type") == "RemoveNotificationMessage" for m in watcher.received)
        assert not any(arm.runner.push is not None for arm in lab.arms)
        watcher.close()
    finally:
        shutdown(app, lab, server)


def test_a_paused_lab_sends_its_arms_and_plots_once_then_nothing_until_they_move():
    """update_scene over a paused lab's snapshots sends the arms' scene and the plots once (the trace with them,
    on an even frame), then nothing however many frames pass (each message costs every page a frame: seconds on
    software WebGL); the first frame after the lab runs again sends both."""
    import viser

    from opspace_lab.server.app import LabApp
    from tests.support import free_port

    clock = Clock()
    lab = Lab(osl.load_robot(), (5, 6), recordings=None, clock=clock)
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        app = LabApp(lab, server)
        sent = {"arms": 0, "plots": 0}

        def counted(name, send):
            def call(*args, **kwargs):
                sent[name] += 1
                return send(*args, **kwargs)
            return call

        app.row.update = counted("arms", app.row.update)
        app.plots.draw = counted("plots", app.plots.draw)
        tick(lab, clock, 1.0)
        lab.post(commands.Pause(True))
        tick(lab, clock, 0.3)
        assert lab.paused
        for frame in range(1, 41):  # an odd frame first: the arms without their trace, then once more with it
            app.update_scene(lab.snapshot(), frame)
        assert sent == {"arms": 2, "plots": 1}, sent
        lab.post(commands.Pause(False))
        tick(lab, clock, 0.3)
        app.update_scene(lab.snapshot(), 0)
        assert sent == {"arms": 3, "plots": 2}, sent
    finally:
        server.stop()
