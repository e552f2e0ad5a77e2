"""The browser lab, in process: a websocket client speaks viser's protocol to the running server."""

import json

import numpy as np
import pytest

import opspace_lab as osl
from opspace_lab.live import commands
from opspace_lab.server import serve, shutdown
from opspace_lab.server._viser_compat import click_callbacks
from opspace_lab.server.pointer import scaled_pointer
from tests.conftest import LineReader, wait_for
from tests.support import Client, free_port as _free_port


_wait = wait_for  # conftest: poll a condition, generous timeout


@pytest.fixture
def lab_server(tmp_path):
    app, lab, server = serve("127.0.0.1", _free_port(), recordings=tmp_path, block=False)
    yield app, lab, server
    shutdown(app, lab, server)


def test_starts_moving_figure8_slow_under_controller_5(lab_server):
    """The lab runs by itself from the start: sim time advances, and the hand tracks the figure 8 (its real-time
    factor is a benchmark: python -m opspace_lab.perf live)."""
    app, lab, server = lab_server
    t0 = lab.snapshot().t
    assert _wait(lambda: lab.snapshot().t > t0 + 1.5)
    snap = lab.snapshot().arms[0]
    assert snap.status.task == "figure8_slow" and snap.status.controller == 5
    assert np.linalg.norm(snap.hand - snap.target) < 0.01



def test_the_arms_are_drawn_only_while_a_page_is_connected(lab_server):
    """With no page the scene thread leaves the 3D nodes as they were (it drew them for nobody); a page that
    connects gets the arm where the lab has it, and the panel's clock runs with or without one."""
    app, lab, server = lab_server
    hands, offset = app.row.hands, app.scenes[0].offset  # every arm's hand frame, instance 0 the first arm's

    def hand():  # in the arm's frame, as the snapshot has it
        return np.array(hands.batched_positions[0]) - offset

    t0 = lab.snapshot().t
    assert _wait(lambda: lab.snapshot().t > t0 + 1.0)  # the hand moved along the figure 8 meanwhile
    before = hand()
    assert _wait(lambda: lab.snapshot().t > t0 + 1.5)
    np.testing.assert_array_equal(hand(), before)  # not drawn
    assert np.linalg.norm(lab.snapshot().arms[0].hand - before) > 1e-3
    c = Client(server.get_port())
    try:
        assert _wait(lambda: np.linalg.norm(hand() - before) > 1e-3)  # drawn again
        assert _wait(lambda: np.linalg.norm(hand() - lab.snapshot().arms[0].hand) < 0.02)
    finally:
        c.close()

def test_gui_switches_controller_and_task_bumplessly_and_records_events(lab_server):
    app, lab, server = lab_server
    c = Client(server.get_port())
    assert _wait(lambda: len(server.get_clients()) == 1)
    tau_before = lab.arm.runner.tau.copy()
    c.gui(app.controller, "6: gauss")
    assert _wait(lambda: any(text.startswith("controller -> 6") for _, text in lab.arm.events))
    c.gui(app.task, "star_fast_high")
    assert _wait(lambda: any(text == "task -> star_fast_high" for _, text in lab.arm.events))
    assert lab.arm.runs == 1  # switches are not resets: the run goes on, each in a segment of its own
    c.close()
    lab.stop()
    from opspace_lab.record.reader import read_recording

    index = json.loads((lab.session.dir / "index.json").read_text())["segments"]
    assert [(g["task"], g["controller"], g["started_by"]) for g in index] == [
        ("figure8_slow", 5, "start"), ("figure8_slow", 6, "controller -> 6"),
        ("star_fast_high", 6, "task -> star_fast_high")]
    assert [g["file"] for g in index] == ["001_a1_figure8_slow_c5.rrd", "002_a1_figure8_slow_c6.rrd",
                                          "003_a1_star_fast_high_c6.rrd"]
    for a, b in zip(index, index[1:]):  # bumpless: the next segment starts at the next control step
        assert b["t_start"] == pytest.approx(a["t_end"] + 1 / 1080, abs=1e-9)
    second = read_recording(lab.session.dir / index[1]["file"])
    assert any(t.startswith("controller -> 6") for _, _, t in second.events) and second.finalised
    assert second.settings["controller"] == 6 and second.settings["t_origin"] == pytest.approx(index[1]["t_start"])
    third = read_recording(lab.session.dir / index[2]["file"])
    assert "task -> star_fast_high" in [t for _, _, t in third.events] and third.settings["task"] == "star_fast_high"
    assert np.abs(tau_before).max() < 100


def test_bumpless_switch_torque_jump_is_bounded():
    """Switching from 5 to any other controller mid-figure: from one step to the next the commanded torque
    changes by less than TAU_JUMP_LIMIT, through the switch and its cross-fade, though the two laws differ by
    several N m (controller 6 leaves the null-space gravity uncompensated)."""
    from opspace_lab.live.lab import TAU_JUMP_LIMIT, Lab

    worst_gap = 0.0
    for number in (1, 2, 3, 4, 6, 7, 8):
        lab = Lab(osl.load_robot(), recordings=None)
        lab.tick(1080)
        k0 = lab.arm.runner.k
        r = lab.arm.runner
        q, qd = r.sim.q(), r.sim.qd()
        fresh = osl.make_controller(number, r.model, lab.arm.gains(number))
        other = osl.make_controller(5, r.model, lab.arm.gains(5))
        gap = fresh.torque(q, qd, r.target(r.t), r.sim.dt) - other.torque(q, qd, r.target(r.t), r.sim.dt)
        worst_gap = max(worst_gap, np.abs(gap).max())
        lab.post(commands.SetController(number, arm=0))
        lab.tick(400)
        tau = lab.arm.log["tau_cmd"][k0 - 5:k0 + 400]
        jumps = np.abs(np.diff(tau, axis=0)).max()
        assert jumps < TAU_JUMP_LIMIT, (number, jumps)
    assert worst_gap > 3.0  # the laws really differ: without the fade this would be a jump


def test_drag_applies_a_spring_force_at_the_grabbed_point_and_release_removes_it(lab_server):
    app, lab, server = lab_server
    c = Client(server.get_port())
    assert _wait(lambda: len(server.get_clients()) == 1)
    sim = lab.arm.runner.sim
    b = sim.model.body("R_WR").id
    grab = sim.data.xpos[b] + sim.data.xmat[b].reshape(3, 3) @ np.array([0.0, 0.0, 0.15])
    c.drag("start", "/arms/R_WR", grab, grab + np.array([0.0, 0.0, 0.10]), instance=0)
    assert _wait(lambda: np.abs(sim.data.xfrc_applied[b, :3]).max() > 1.0)
    lab.post(commands.Pause(True))  # freeze the run to read one consistent state
    assert _wait(lambda: lab.snapshot().status.paused)  # the paused tick is published: no step runs now
    force, point = sim.push_state()
    np.testing.assert_array_equal(sim.data.xfrc_applied[b, :3], force)
    assert force[2] > 0  # toward the pointer (up)
    # the wrench is the force at the grabbed point, expressed at the body's COM (computed before the last step,
    # so the point has moved on by one step since: a fraction of a millimetre)
    np.testing.assert_allclose(sim.data.xfrc_applied[b, 3:], np.cross(point - sim.data.xipos[b], force), atol=5e-3)
    lab.post(commands.Pause(False))
    c.drag("update", "/arms/R_WR", grab, grab + np.array([0.0, 0.1, 0.0]), instance=0)
    (_, _, scale), = app.pointer.drags.values()  # the spring's end moves M_PER_PX a pixel of the pointer (pointer.py)
    end = scaled_pointer(grab, grab + np.array([0.0, 0.1, 0.0]), scale)
    assert 0.1 < scale < 1.0 and end[1] > grab[1] + 0.01
    assert _wait(lambda: lab.arm.runner.sim._spring is not None
                 and np.allclose(lab.arm.runner.sim._spring[0], end, atol=1e-9))
    c.drag("end", "/arms/R_WR", grab, grab, instance=0)
    assert _wait(lambda: not sim.data.xfrc_applied.any())
    assert any(text.startswith("drag start: R_WR") for _, text in lab.arm.events)
    c.close()


def test_a_click_on_a_link_names_it_and_says_how_to_push_it(lab_server):
    """Every link of the arm is clickable (so viser outlines it under the pointer: tests/test_browser.py); a click
    names the link in the notice, which fades like any notice."""
    app, lab, server = lab_server
    c = Client(server.get_port())
    assert _wait(lambda: len(server.get_clients()) == 1)
    assert all(click_callbacks(h) for h in app.row.links.values())
    c.send({"type": "SceneNodeClickMessage", "name": "/arms/R_WR", "instance_index": 0,
            "ray_origin": [0.0, 2.0, 0.0], "ray_direction": [0.0, -1.0, 0.0], "screen_pos": [0.5, 0.5],
            "modifier": None, "owner": ""})
    assert _wait(lambda: app.notice.content.startswith("Arm 1, **R_WR**, the link its wrist supination/pronation joint "
                                                       "turns: press on it and drag"))
    c.close()


def test_disconnecting_mid_drag_releases_the_push(lab_server):
    app, lab, server = lab_server
    c = Client(server.get_port())
    assert _wait(lambda: len(server.get_clients()) == 1)
    sim = lab.arm.runner.sim
    b = sim.model.body("R_HR").id
    grab = sim.data.xpos[b].copy()
    c.drag("start", "/arms/R_HR", grab, grab + np.array([0.1, 0.0, 0.0]), instance=0)
    assert _wait(lambda: np.abs(sim.data.xfrc_applied[b, :3]).max() > 1.0)
    c.close()
    assert _wait(lambda: not sim.data.xfrc_applied.any())
    assert lab.arm.drag_owner is None


def test_bad_gui_input_is_refused_reverted_and_announced_once(lab_server):
    """Every refused value leaves the lab as it was, is sent back to the client as the current value, and shows
    one notice, which the next accepted change clears."""
    app, lab, server = lab_server
    c = Client(server.get_port(), keep=True)
    assert _wait(lambda: len(server.get_clients()) == 1)
    kp = app.gains["Kp"]
    assert _wait(lambda: c.gui_values(kp) == [50.0])  # the start's sync of the sliders has arrived
    for value in (float("nan"), -5.0, 1e9, "75", True, [1, 2]):
        app.clear_notice()  # clear the previous notice
        n = len(c.gui_values(kp))
        c.gui(kp, value)
        assert _wait(lambda: len(c.gui_values(kp)) > n and "Kp" in app.notice.content), value  # the revert too
        assert c.gui_values(kp)[-1] == 50.0 and kp.value == 50.0
        assert app.notice.content.startswith("**Refused:**")
    c.gui(app.task, "moonwalk")
    assert _wait(lambda: "Task = 'moonwalk'" in app.notice.content)
    assert app.notice.content.count("Refused") == 1
    c.gui(app.model, "/etc/hostname")  # a path from a browser is never opened
    assert _wait(lambda: "Controller's model = '/etc/hostname'" in app.notice.content)
    t_refused = lab.snapshot().t
    assert _wait(lambda: lab.snapshot().t > t_refused + 0.1)  # the lab has drained its mailbox since
    assert "Kp" not in lab.arm.settings.gain_overrides and lab.arm.runner.gains.Kp[0] == 50.0
    assert lab.arm.settings.task == "figure8_slow" and lab.arm.settings.params is None and app.model.value == "preset's"
    c.gui(kp, 60.0)  # accepted: applied, and the notice is cleared
    assert _wait(lambda: lab.arm.runner.gains.Kp[0] == 60.0)
    assert app.notice.content == ""
    c.close()


def test_divergence_is_detected_and_reset_within_one_second_of_sim_time(lab_server):
    app, lab, server = lab_server
    lab.post(commands.SetGain("Kp", 5e6, arm=0))
    lab.post(commands.SetGain("Kd", 0.0, arm=0))
    assert _wait(lambda: lab.arm.runs >= 2)
    assert _wait(lambda: any("its law went unstable" in m for m in lab.snapshot().status.messages))
    assert lab.arm.settings.gain_overrides == {}  # the paper's gains restored
    restarted = lab.arm.started  # on the lab's clock, the task from its start
    assert _wait(lambda: lab.snapshot().t > restarted + 0.5)
    assert np.linalg.norm(lab.snapshot().arms[0].hand - lab.snapshot().arms[0].target) < 0.02


def test_lab_reports_divergence_time_in_sim_time():
    """Stepped by hand: from the unstable change to the reset, less than 1 s of sim time passes."""
    from opspace_lab.live.lab import Lab

    lab = Lab(osl.load_robot(), recordings=None)
    lab.tick(540)
    t0 = lab.arm.runner.t
    lab.post(commands.SetGain("Kp", 5e6, arm=0))
    lab.post(commands.SetGain("Kd", 0.0, arm=0))
    steps = 0
    while lab.arm.runs == 1 and steps < 2000:
        lab.tick(1)
        steps += 1
    assert lab.arm.runs == 2 and steps * lab.arm.runner.sim.dt < 1.0 and t0 > 0


def test_binding_beyond_loopback_warns():
    from opspace_lab.server.launch import bind_warning

    assert bind_warning("127.0.0.1") is None and bind_warning("localhost") is None
    assert "anyone" in bind_warning("0.0.0.0") and "0.0.0.0" in bind_warning("0.0.0.0")


def test_sigterm_stops_the_server_and_finalises_the_last_recording(tmp_path, spawn):
    """Once a second of sim time has reached the file, SIGTERM: exit 0, and the file is finalised with all of it."""
    import signal
    import subprocess
    import sys

    from opspace_lab.record.reader import read_recording

    port = _free_port()
    proc = spawn([sys.executable, "-m", "opspace_lab.cli", "serve", "--port", str(port), "--recordings",
                  str(tmp_path)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    out = LineReader(proc.stdout)
    line = out.wait_for("opspace-lab serving at")
    assert line and f"http://localhost:{port}" in line and "bound to 127.0.0.1" in line, out.text()

    def recorded() -> int:
        try:
            return read_recording(next(tmp_path.glob("*/*.rrd"))).metrics()["samples"]
        except (StopIteration, ValueError, KeyError):
            return 0

    assert _wait(lambda: recorded() > 1080)  # a second of sim time at 1080 Hz has been flushed to the file
    before = recorded()
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(120) == 0, out.text()
    files = sorted(tmp_path.glob("*/*.rrd"))
    assert len(files) == 1
    rec = read_recording(files[0])
    assert rec.finalised and rec.events[-1][2] == "end: server stopped"
    assert rec.metrics()["samples"] >= before
    assert rec.metrics()["rms_position_m"] < 0.005


def test_plant_changes_start_a_new_run_and_recording(tmp_path):
    """Preset, model and knob changes rebuild the plant: a new run at the default posture, a new file."""
    from opspace_lab.live.lab import REBUILD_INTERVAL, Lab

    clock = [0.0]
    lab = Lab(osl.load_robot(), recordings=tmp_path, clock=lambda: clock[0])
    real_tick = lab.tick

    def tick(steps):  # each tick a rebuild interval later: these rebuilds are not a burst
        clock[0] += REBUILD_INTERVAL
        return real_tick(steps)

    lab.tick = tick
    lab.tick(200)
    first = lab.arm.recording.path
    lab.post(commands.SetKnob("payload", 0.5))
    lab.tick(200)
    assert lab.arm.runs == 2 and lab.arm.recording.path != first
    assert lab.arm.runner.sim.model.body("payload").mass[0] == pytest.approx(0.5)
    lab.post(commands.SetPreset("sarcos"))
    lab.tick(200)
    assert lab.arm.runs == 3 and lab.arm.runner.preset.name == "sarcos" and lab.arm.runner.decim == 1080 // 540
    lab.post(commands.SetParams("exact"))
    lab.tick(10)
    assert lab.arm.runner.model.params_name.startswith("exact")
    lab.post(commands.SetSetting("medium", arm=0))  # refused by the lab too, with a notice; the run goes on
    lab.tick(10)
    assert any("unknown gain setting 'medium'" in m for m in lab.messages) and lab.arm.runs == 4
    lab.stop()
    assert len(list(tmp_path.glob("*/*.rrd"))) == 4


def test_serve_offers_parameter_files_in_the_model_menu_and_refuses_bad_ones(tmp_path):
    from opspace_lab.model.params import save_params

    robot = osl.load_robot()
    path = tmp_path / "fitted.txt"
    save_params(path, osl.controller_model(robot).link_params())
    app, lab, server = serve("127.0.0.1", _free_port(), recordings=None, block=False, models=[str(path)])
    try:
        assert str(path) in app.model.options
        client = Client(server.get_port())
        assert _wait(lambda: client.frames > 0)
        client.gui(app.model, str(path))
        assert _wait(lambda: lab.arm.runner.model.params_name == str(path))
        client.close()
    finally:
        shutdown(app, lab, server)
    bad = tmp_path / "bad.txt"
    bad.write_text("R_SFE 1 2 3\n")
    with pytest.raises(ValueError, match="has 3 values"):
        serve("127.0.0.1", _free_port(), recordings=None, block=False, models=[str(bad)])
