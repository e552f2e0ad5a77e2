"""The lab server under bad input, bursts and faults: values are checked at the door, floods coalesce, rebuilds are
rate limited, the simulation thread survives what goes wrong, an instructor token decides who drives, and pages of
other origins are turned away. In process (websocket clients on localhost) and through the command line."""

import random
import subprocess
import sys

import numpy as np
import pytest

import opspace_lab as osl
from opspace_lab.live import commands
from opspace_lab.record.reader import read_recording
from opspace_lab.server import serve, shutdown
from opspace_lab.server.launch import bind_warning, is_loopback, url
from opspace_lab.live.lab import REBUILD_INTERVAL, Lab
from tests.conftest import wait_for
from tests.support import Client, free_port as _free_port


@pytest.fixture
def lab_server(tmp_path):
    app, lab, server = serve("127.0.0.1", _free_port(), recordings=tmp_path, block=False)
    yield app, lab, server
    shutdown(app, lab, server)


def _refused(app, text: str) -> bool:
    """The refusal is shown: in the panel's notice, or on the refused page's own part of the panel."""
    return text in app.notice.content or any(text in note.content for _, _, note in app.instructor.fields.values())


def _advancing(lab, seconds: float = 0.5) -> bool:
    """The sim clock moves on by `seconds` of sim time (waited for, not slept)."""
    t0 = lab.snapshot().t
    return wait_for(lambda: lab.snapshot().t > t0 + seconds)


def _scan_recording(path) -> dict:
    """Every recorded series: no NaN or inf anywhere."""
    rec = read_recording(path)
    bad = {name: int(np.sum(~np.isfinite(v))) for name, (_, v) in rec.series.items() if not np.all(np.isfinite(v))}
    return bad


def _samples(path) -> int:
    try:
        return read_recording(path).metrics()["samples"]
    except ValueError:  # not written yet, or caught mid-write
        return 0


def test_drags_with_bad_positions_or_links_never_reach_the_simulation(lab_server, tmp_path):
    app, lab, server = lab_server
    c = Client(server.get_port())
    assert wait_for(lambda: len(server.get_clients()) == 1)
    sim = lab.arm.runner.sim
    b = sim.model.body("R_WR").id
    grab = sim.data.xpos[b].copy()
    q0 = sim.q()
    for bad in ([np.nan, 0, 0], [np.inf, 0, 0], [1e308, 0, 0], [0, -1e9, 0]):
        c.drag("start", "/arms/R_WR", bad, bad, instance=0)
        c.drag("start", "/arms/R_WR", grab, bad, instance=0)
    c.drag("start", "/arms/no_such_link", grab, grab + 0.1, instance=0)
    c.drag("start", "/pedestal", grab, grab + 0.1)
    assert wait_for(lambda: "drag refused" in app.notice.content)
    assert _advancing(lab)
    assert not sim.data.xfrc_applied.any() and lab.arm.drag_owner is None
    assert np.all(np.isfinite(sim.q())) and np.abs(sim.q() - q0).max() < 0.5
    c.drag("start", "/arms/R_WR", grab, grab + np.array([0.0, 0.0, 0.1]), instance=0)  # a good drag still works
    assert wait_for(lambda: np.abs(sim.data.xfrc_applied[b, :3]).max() > 1.0)
    c.drag("update", "/arms/R_WR", grab, [np.nan, np.nan, np.nan], instance=0)  # refused at the door: the spring stays
    c.drag("end", "/arms/R_WR", grab, grab, instance=0)
    assert wait_for(lambda: not sim.data.xfrc_applied.any())
    c.close()
    lab.stop()
    assert _scan_recording(lab.arm.recording.path) == {}


def test_a_burst_of_100_resets_rebuilds_at_most_twice_and_the_arm_moves_on():
    clock = [0.0]
    lab = Lab(osl.load_robot(), recordings=None, clock=lambda: clock[0])
    lab.tick(100)
    clock[0] += REBUILD_INTERVAL
    runs = lab.arm.runs
    for _ in range(100):
        lab.post(commands.Reset())
    lab.tick(10)  # the first reset of the burst applies now (the interval had passed) ...
    clock[0] += 0.1
    for _ in range(100):
        lab.post(commands.Reset())
        lab.tick(1)  # ... the others wait, coalesced into one
    assert lab.arm.runs == runs + 1
    clock[0] += REBUILD_INTERVAL
    lab.tick(1080)  # one more rebuild, then a second of sim time
    assert lab.arm.runs == runs + 2 and lab.arm.runner.t >= 1.0 - 1e-9


def test_a_burst_of_100_resets_from_a_browser_leaves_the_simulation_advancing(lab_server):
    app, lab, server = lab_server
    c = Client(server.get_port())
    assert wait_for(lambda: len(server.get_clients()) == 1)
    runs = lab.arm.runs
    for _ in range(100):
        c.gui(app.run_buttons, "Reset")
    assert wait_for(lambda: lab.arm.runs > runs)
    assert _advancing(lab, 1.0)  # within a second of sim time after the burst, the run goes on
    assert lab.arm.runs <= runs + 3
    c.close()


def test_record_toggles_are_rate_limited(tmp_path):
    clock = [0.0]
    lab = Lab(osl.load_robot(), recordings=tmp_path, clock=lambda: clock[0])
    lab.tick(10)
    for i in range(100):
        lab.post(commands.SetRecording(i % 2 == 0))
        lab.tick(1)
        clock[0] += 0.01  # 100 toggles in one second
    clock[0] += REBUILD_INTERVAL
    lab.tick(1)
    lab.stop()
    assert len(list(tmp_path.glob("*/*.rrd"))) <= 3  # the start's, at most one toggle per interval


def test_a_slider_flood_coalesces_to_its_last_value():
    lab = Lab(osl.load_robot(), recordings=None)
    for v in np.linspace(10.0, 80.0, 2000):
        lab.post(commands.SetGain("Kp", float(v), arm=0))
    lab.tick(1)
    assert [t for _, t in lab.arm.events if t.startswith("gain Kp")] == ["gain Kp -> 80.0"]
    assert lab.arm.runner.gains.Kp[0] == 80.0


def test_a_raising_controller_resets_the_lab_and_the_thread_keeps_running(lab_server):
    app, lab, server = lab_server
    lab.post(commands.SetTask("star_fast_high"))
    assert wait_for(lambda: lab.arm.settings.task == "star_fast_high")
    runs = lab.arm.runs

    def broken(*args, **kwargs):
        raise RuntimeError("injected fault")

    lab.arm.runner.ctrl.command = broken  # the per-step entry the runner calls
    assert wait_for(lambda: lab.arm.runs > runs)
    assert wait_for(lambda: any("Simulation error (RuntimeError: injected fault)" in m
                                for m in lab.snapshot().status.messages))
    assert lab.arm.settings.task == "figure8_slow"  # the defaults
    assert lab._thread.is_alive() and _advancing(lab)


def test_a_failing_recorder_stops_recording_with_a_notice_and_the_run_goes_on(lab_server):
    app, lab, server = lab_server
    path = lab.arm.recording.path
    assert wait_for(lambda: _samples(path) > 100)

    def full(*args, **kwargs):
        raise OSError(28, "No space left on device")

    runs = lab.arm.runs
    lab.arm.recording.recorder.send = full
    assert wait_for(lambda: not lab.arm.recording.on)
    assert wait_for(lambda: any("Recording stopped" in m for m in lab.snapshot().status.messages))
    assert lab.arm.runs == runs and lab._thread.is_alive() and _advancing(lab)
    assert wait_for(lambda: app.record.value is False)  # the checkbox says so
    assert _samples(path) > 100  # what was written stays readable


def test_with_a_token_only_the_instructor_drives(tmp_path):
    app, lab, server = serve("127.0.0.1", _free_port(), recordings=None, block=False, token="s3cret-token")
    try:
        watcher = Client(server.get_port(), address="127.0.0.2")  # a student's machine: token tries per address
        assert wait_for(lambda: len(app.instructor.fields) == 1)
        instructor = Client(server.get_port())
        assert wait_for(lambda: len(app.instructor.fields) == 2)
        ids = sorted(app.instructor.fields)
        watcher_id, instructor_id = ids
        watcher.gui(app.gains["Kp"], 60.0)
        assert wait_for(lambda: _refused(app, "only the instructor drives"))
        sim = lab.arm.runner.sim
        grab = sim.data.xpos[sim.model.body("R_WR").id].copy()
        watcher.drag("start", "/arms/R_WR", grab, grab + 0.1, instance=0)
        for client, cid, token in ((watcher, watcher_id, "wrong"), (instructor, instructor_id, "s3cret-token")):
            field, button, _ = app.instructor.fields[cid]
            client.gui(field, token)
            client.gui(button, True)
        assert wait_for(lambda: instructor_id in app.gate.drivers)
        assert watcher_id not in app.gate.drivers
        instructor.gui(app.gains["Kp"], 70.0)
        assert wait_for(lambda: lab.arm.runner.gains.Kp[0] == 70.0)
        assert not sim.data.xfrc_applied.any() and lab.arm.drag_owner is None
        watcher.close()
        instructor.close()
    finally:
        shutdown(app, lab, server)


def test_serve_prints_no_url_with_the_token_and_says_how_the_instructor_drives(spawn):
    from tests.conftest import LineReader

    port = _free_port()
    proc = spawn([sys.executable, "-m", "opspace_lab", "serve", "--port", str(port), "--no-record", "--token",
                  "a b/c-token"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    out = LineReader(proc.stdout)
    assert out.wait_for("instructor: open the lab's URL"), out.text()
    assert "'Instructor: drive the lab' folder" in out.text() and "enter the token" in out.text()
    assert "a b/c-token" not in out.text() and "a%20b" not in out.text() and "drive/" not in out.text()


def test_a_websocket_path_carrying_the_token_is_no_credential():
    import viser
    from websockets.sync.client import connect

    app, lab, server = serve("127.0.0.1", _free_port(), recordings=None, block=False, token="s3cret-token")
    try:
        port = server.get_port()
        c = Client(port)
        c.ws.close()
        c.ws = connect(f"ws://127.0.0.1:{port}/drive/s3cret-token", subprotocols=[f"viser-v{viser.__version__}"])
        c.send({"type": "ViewerCameraMessage", "wxyz": [1.0, 0, 0, 0], "position": [1.0, 1.9, 0.4], "fov": 1.0,
                "near": 0.01, "far": 100.0, "image_height": 600, "image_width": 800, "look_at": [0.3, 0.3, 0],
                "up_direction": [0, 0, 1]})
        c.gui(app.gains["Kp"], 60.0)
        assert wait_for(lambda: _refused(app, "only the instructor drives"))
        assert lab.arm.runner.gains.Kp[0] == 50.0
        c.ws.close()
    finally:
        shutdown(app, lab, server)


def test_a_page_of_another_origin_is_turned_away_at_the_handshake(lab_server):
    from websockets.exceptions import InvalidStatus

    app, lab, server = lab_server
    port = server.get_port()
    with pytest.raises(InvalidStatus) as refused:  # before the websocket opens: it receives nothing of the lab
        Client(port, headers={"Origin": "http://evil.example"})
    assert refused.value.response.status_code == 403
    own = Client(port, headers={"Origin": f"http://127.0.0.1:{port}"})
    assert wait_for(lambda: len(server.get_clients()) == 1)
    own.gui(app.gains["Kp"], 65.0)
    assert wait_for(lambda: lab.arm.runner.gains.Kp[0] == 65.0)
    own.close()


def test_allow_origin_admits_a_named_origin():
    app, lab, server = serve("127.0.0.1", _free_port(), recordings=None, block=False,
                             allow_origins=["http://lecture.example:9000"])
    try:
        c = Client(server.get_port(), headers={"Origin": "http://lecture.example:9000"})
        assert wait_for(lambda: len(server.get_clients()) == 1)
        c.close()
    finally:
        shutdown(app, lab, server)


def test_fuzz_every_message_kind_for_a_bounded_time(lab_server):
    """400 random messages of every kind (every control with junk and good values, drags, resets, record
    toggles): the server stays up, the sim clock advances, no NaN reaches the simulation or the recording."""
    app, lab, server = lab_server
    rng = random.Random(1)
    c = Client(server.get_port())
    assert wait_for(lambda: len(server.get_clients()) == 1)
    junk = [float("nan"), float("inf"), -1e308, 1e308, "75", "", "/etc/passwd", None, True, [1, 2], {"a": 1}, -1, 0,
            0.5, 3]
    handles = [h for _, h in app._handles]
    sim = lab.arm.runner.sim
    grab = sim.data.xpos[sim.model.body("R_EB").id].copy()
    for i in range(400):
        kind = rng.random()
        if kind < 0.6:
            h = rng.choice(handles)
            options = list(getattr(h, "options", ()) or ())
            c.gui(h, rng.choice(junk + options))
        elif kind < 0.9:
            point = [rng.choice([grab[0], float("nan"), 1e6]), grab[1], grab[2] + rng.uniform(-0.2, 0.2)]
            c.drag(rng.choice(["start", "update", "end", "bogus"]), rng.choice(["/arms/R_EB", "/arms/R_WR", "/x"]),
                   grab, point, instance=rng.choice([0, None]))
        else:
            c.send({"type": "GuiUpdateMessage", "uuid": "no-such-uuid", "updates": {"value": 1}})
    c.drag("end", "/arms/R_EB", grab, grab, instance=0)
    c.gui(app.run_buttons, "Resume")  # the fuzz may have left it paused or in slow motion, as a class might
    c.gui(app.speed, 1.0)
    assert wait_for(lambda: not lab.paused and lab.pacing.speed == 1.0)
    assert lab._thread.is_alive() and _advancing(lab, 0.5)
    assert np.all(np.isfinite(lab.arm.runner.sim.q())) and np.all(np.isfinite(lab.arm.runner.sim.data.xfrc_applied))
    c.close()
    lab.stop()
    for path in {lab.arm.recording.path, *lab.session.recordings.glob("*/*.rrd")} - {None}:
        assert _scan_recording(path) == {}, path


def test_a_setting_that_diverges_again_after_its_reset_restores_the_defaults():
    """Sensor noise of 10 mrad without a filter makes the ideal plant diverge within a fraction of a second; the
    divergence reset keeps the knob, so the lab would reset forever: the second divergence restores the defaults."""
    lab = Lab(osl.load_robot(), recordings=None)
    lab.arm.settings.knobs = {"sensor_noise": 0.01}
    lab.arm.new_run("knob -> sensor_noise 0.01")
    runs = lab.arm.runs
    for _ in range(40):
        lab.tick(108)
    assert lab.arm.settings.knobs == {} and lab.arm.runs <= runs + 3
    assert any("diverged again right after a reset" in m for m in lab.messages)
    assert lab.arm.runner.t > 1.0  # and the arm moves on


def test_the_status_line_never_shows_a_negative_real_time_factor():
    clock = [0.0]
    lab = Lab(osl.load_robot(), recordings=None, clock=lambda: clock[0])
    for _ in range(3):
        clock[0] += 1.5
        lab.tick(1080)
    clock[0] += REBUILD_INTERVAL
    lab.post(commands.Reset())
    lab.tick(0)
    clock[0] += 1.5
    lab.tick(10)
    assert lab.snapshot().status.rtf >= 0.0


def test_urls_and_loopback():
    assert url("::1", 8080) == "http://[::1]:8080" and url("localhost", 80) == "http://localhost:80"
    assert all(is_loopback(h) for h in ("127.0.0.1", "127.0.0.2", "127.255.0.9", "::1", "localhost"))
    assert not any(is_loopback(h) for h in ("0.0.0.0", "10.0.0.1", "::", "lab.example"))
    assert bind_warning("127.0.0.2") is None
    assert "without an instructor token" in bind_warning("0.0.0.0") and "anyone" in bind_warning("0.0.0.0")
    assert "only a browser that enters the instructor token" in bind_warning("0.0.0.0", token="T")


def _cli(spawn, *args, timeout=120):
    return spawn.run([sys.executable, "-m", "opspace_lab", *args], timeout=timeout)


@pytest.mark.parametrize("port", ["-1", "0", "70000", "http"])
def test_serve_refuses_a_port_out_of_range(spawn, port):
    code, out, err = _cli(spawn, "serve", "--port", port, "--no-record")
    assert code == 2 and "port" in err and "Traceback" not in err


def test_cli_refuses_bad_files_and_workers_with_a_clear_error(spawn, tmp_path):
    blocker = tmp_path / "plain_file"
    blocker.write_text("x")
    code, _, err = _cli(spawn, "serve", "--recordings", str(blocker / "sub"))
    assert code == 2 and str(blocker / "sub") in err and "cannot be written" in err and "Traceback" not in err
    binary = tmp_path / "fit.bin"
    binary.write_bytes(bytes(range(256)) * 4)
    code, _, err = _cli(spawn, "serve", "--no-record", "--params", str(binary))
    assert code == 2 and str(binary) in err and "not a readable text file" in err and "Traceback" not in err
    code, _, err = _cli(spawn, "bench", "--workers", "0", "--tasks", "step", "--controllers", "5")
    assert code == 2 and "--workers" in err and "at least 1" in err


def test_a_physically_inconsistent_parameter_file_is_named_and_needs_a_flag(tmp_path):
    from opspace_lab.model.params import LinkParams, save_params
    from opspace_lab.server.launch import check_models

    robot = osl.load_robot()
    params = osl.controller_model(robot).link_params()
    p = params["R_SFE"]
    params["R_SFE"] = LinkParams(-2.0, p.mc, p.I_o, p.viscous)
    path = tmp_path / "negative_mass.txt"
    save_params(path, params)
    with pytest.raises(ValueError, match=r"link R_SFE: mass -2 kg is not positive.*--allow-inconsistent"):
        check_models([str(path)], robot)
    assert check_models([str(path)], robot, allow_inconsistent=True) == (str(path),)
    from opspace_lab.cli import main

    assert main(["run", "--task", "step", "--params", str(path)]) == 2  # named, with the flag to pass
    assert main(["run", "--task", "step", "--params", str(path), "--allow-inconsistent", "--json"]) == 0
    assert main(["run", "--task", "step", "--preset", "sarcos", "--params", "sl_identified", "--json"]) == 0


def test_cli_serve_prints_a_bracketed_ipv6_url(spawn, tmp_path):
    import socket

    try:
        with socket.socket(socket.AF_INET6) as s:
            s.bind(("::1", 0))
            port = s.getsockname()[1]
    except OSError:
        pytest.skip("no IPv6 loopback on this machine")
    from tests.conftest import LineReader

    proc = spawn([sys.executable, "-m", "opspace_lab", "serve", "--host", "::1", "--port", str(port), "--no-record"],
                 stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    out = LineReader(proc.stdout)
    line = out.wait_for("opspace-lab serving at")
    assert line and f"http://[::1]:{port}" in line, out.text()
    assert "WARNING" not in out.text()
