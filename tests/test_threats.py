"""The lab against what a classroom network can send it (issue 28; the threat model is docs/deployment.md's):
every message type viser defines sent by a watcher, uploads, floods and then SIGTERM, DNS-rebinding headers,
markdown payloads, token guessing, unbindable addresses, and every bad invocation of the command line. Each test
states what a watcher, a curious student or another site in the same browser must not be able to do."""

import asyncio
import base64
import dataclasses
import io
import json
import logging
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import typing
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import msgpack
import numpy as np
import pytest
import viser
from websockets.exceptions import ConnectionClosed

import opspace_lab as osl
from opspace_lab.record.reader import read_recording
from opspace_lab.record.writer import SEND_PERIOD
from opspace_lab.live import commands
from opspace_lab.server import serve, shutdown
from opspace_lab.server._viser_compat import handle_uuid, live_connection, message_types
from opspace_lab.server.door import BURST, MAX_MESSAGE, PAGE_MESSAGES, Throttle
from opspace_lab.server.gate import TOKEN_INTERVAL, Gate
from opspace_lab.server.instructor import FOLDER
from opspace_lab.live.lab import REBUILD_INTERVAL, Lab
from opspace_lab.server.reach import interface_addresses
from tests.conftest import LineReader, wait_for
from opspace_lab.lessons import LESSONS
from opspace_lab.lessons.live import syllabus
from tests.support import Client, free_port, instructor

TOKEN = "lecture-7-token"


@pytest.fixture
def lab_with_token(tmp_path):
    app, lab, server = serve("127.0.0.1", free_port(), recordings=tmp_path, block=False, token=TOKEN)
    yield app, lab, server
    shutdown(app, lab, server)


def _state(lab) -> dict:
    """What a watcher must not change: every arm's settings and run, the lab's clock settings and recording."""
    return {"arms": [(a.settings.controller, a.settings.task, a.settings.preset, a.settings.params,
                      a.settings.setting, dict(a.settings.gain_overrides), dict(a.settings.knobs),
                      a.settings.drag_stiffness, a.runs, a.recording.on, str(a.recording.path)) for a in lab.arms],
            "paused": lab.paused, "speed": lab.pacing.speed, "selected": lab.selected, "mirror": lab.drags.mirror,
            "segments": len(lab.session.segments)}


def _value(hint, name: str, aim: dict):
    """A value of the declared type, aimed at the lab where the field's name says what it names."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if name in aim:
        return aim[name]
    if origin is typing.Union:
        return _value(next(a for a in args if a is not type(None)), name, aim)
    if origin is typing.Literal:
        return args[0]
    if origin is tuple:
        return [_value(args[0], name, aim)] * (1 if args[-1] is Ellipsis else len(args))
    if origin is dict:
        return {"value": 1.0}
    if dataclasses.is_dataclass(hint):
        return {f.name: _value(h, f.name, aim) for f, h in zip(dataclasses.fields(hint),
                                                               typing.get_type_hints(hint).values())}
    return {str: "x", int: 1, float: 0.5, bool: True, bytes: b"\0" * 64}.get(hint, None)


def _payload(cls, aim: dict) -> dict:
    hints = typing.get_type_hints(cls)
    return {"type": cls.__name__, **{f.name: _value(hints[f.name], f.name, aim) for f in dataclasses.fields(cls)}}


def test_every_message_type_viser_defines_sent_by_a_watcher_leaves_the_lab_untouched(lab_with_token):
    """A watcher sends each of viser's ~120 message types aimed at the lab (the controls' uuids, the arms' links),
    uploads to every control among them (what drove the lab before: an UploadedFile set as Speed, Task, Kp, ...),
    and every control a valid new value: the lab's state, its recordings and another watcher's view of the
    controls stay as they were, and the sender stays connected (nothing it sent crashed a handler)."""
    app, lab, server = lab_with_token
    port = server.get_port()
    watcher, other = Client(port), Client(port, keep=True)
    assert wait_for(lambda: len(app.instructor.fields) == 2)
    assert wait_for(lambda: lab.snapshot().t > 0.2)
    before, values = _state(lab), {handle_uuid(h): h.value for _, h in app._handles}
    files = set(lab.session.dir.glob("*.rrd"))
    types = message_types()
    assert len(types) > 100 and set(PAGE_MESSAGES) <= set(types)
    sent = 0
    for uuid, (control, handle) in app.gate.controls.items():
        aim = {"uuid": uuid, "name": "/arms/R_EB", "instance_index": 0, "transfer_uuid": f"t-{uuid}",
               "source_component_uuid": uuid, "part_index": 0, "part_count": 1, "size_bytes": 4, "mime_type": "x",
               "filename": "../../etc/passwd", "content": b"\0\0\0\0", "updates": {"value": 1e9}}
        for name, cls in types.items():
            if name not in PAGE_MESSAGES:
                watcher.send(_payload(cls, aim))
                sent += 1
        other_value = next((o for o in control.options if o != handle.value), None) if control.options else 0.5
        watcher.gui(handle, True if control.kind == "checkbox" else other_value)
    sim = lab.arm.runner.sim
    grab = sim.data.xpos[sim.model.body("R_EB").id].copy()
    watcher.drag("start", "/arms/R_EB", grab, grab + 0.2, instance=0)
    watcher.send({"type": "SceneNodeClickMessage", "name": "/arms/R_EB", "instance_index": 0,
                  "ray_origin": [1.0, 1.0, 1.0], "ray_direction": [0.0, 0.0, -1.0], "screen_pos": [0.5, 0.5],
                  "modifier": None, "owner": ""})
    assert wait_for(lambda: app.gate.tally.total() >= sent, timeout=300)
    assert _advancing(lab)
    assert _state(lab) == before and set(lab.session.dir.glob("*.rrd")) == files
    assert not sim.data.xfrc_applied.any() and lab.arm.drag_owner is None
    for uuid, value in values.items():
        seen = [m["updates"]["value"] for m in list(other.received) if m.get("type") == "GuiUpdateMessage"
                and m.get("uuid") == uuid and "value" in m.get("updates", {})]
        assert all(v == value for v in seen if uuid != handle_uuid(app.speed)), (uuid, seen, value)
    watcher.send({"type": "ViewerCameraMessage", "wxyz": [1.0, 0, 0, 0], "position": [1.0, 1.9, 0.4], "fov": 1.0,
                  "near": 0.01, "far": 100.0, "image_height": 600, "image_width": 800, "look_at": [0.3, 0.3, 0],
                  "up_direction": [0, 0, 1]})
    assert watcher.ws.close_code is None  # still connected: nothing crashed its connection
    watcher.close()
    other.close()


def _refused(app, text: str) -> bool:
    """The refusal is shown: in the panel's notice, or on the refused page's own part of the panel."""
    return text in app.notice.content or any(text in note.content for _, _, note in app.instructor.fields.values())


def _advancing(lab, seconds: float = 0.3) -> bool:
    t0 = lab.snapshot().t
    return wait_for(lambda: lab.snapshot().t > t0 + seconds)


def test_an_upload_is_refused_before_viser_buffers_it_and_a_big_frame_closes_the_connection(lab_with_token):
    """The lab has no upload control: an announced upload and its parts never reach viser (counted by the door,
    the controls untouched), and a frame over MAX_MESSAGE (a 16 MB part) closes its connection with 1009 before
    it is read: what one client can make the server hold is bounded by websockets' queue of 16 frames."""
    app, lab, server = lab_with_token
    c = Client(server.get_port())
    uuid = handle_uuid(app.speed)
    refused = app.gate.tally.total()
    c.send({"type": "FileTransferStartUpload", "source_component_uuid": uuid, "transfer_uuid": "t", "filename": "x",
            "mime_type": "x", "part_count": 1000, "size_bytes": 16_000_000})
    for i in range(20):
        c.send({"type": "FileTransferPart", "source_component_uuid": uuid, "transfer_uuid": "t", "part_index": i,
                "content": b"\0" * (MAX_MESSAGE - 200)})
    assert wait_for(lambda: app.gate.tally.total() >= refused + 21)
    assert app.speed.value == 1.0 and lab.pacing.speed == 1.0
    c.send({"type": "FileTransferPart", "source_component_uuid": uuid, "transfer_uuid": "t", "part_index": 21,
            "content": b"\0" * 16_000_000})
    assert wait_for(lambda: c.ws.close_code is not None)
    assert c.ws.close_code == 1009
    assert wait_for(lambda: not server.get_clients())  # viser is done with it before the server stops


def test_malformed_messages_are_one_log_line_each_kind_counted_and_the_connection_goes_on(lab_with_token, caplog):
    """100 frames of each kind of garbage (not msgpack, a text frame, a msgpack list, an unknown type, a GUI
    update with a string for its updates, a camera message of strings): no traceback anywhere in the log, one
    line per kind at the 1st, 10th and 100th, and the same connection's valid message is still applied."""
    app, lab, server = lab_with_token
    caplog.set_level(logging.WARNING)
    c = Client(server.get_port())
    assert wait_for(lambda: len(app.instructor.fields) == 1)
    ours = {live_connection(server, cid) for cid in server.get_clients()}  # (another server's teardown is not it)
    kinds = [b"\xc1\xc1", msgpack.packb([1, 2]), msgpack.packb({"type": "NoSuchMessage"}),
             msgpack.packb({"type": "GuiUpdateMessage", "uuid": "u", "updates": "x"}),
             msgpack.packb({"type": "ViewerCameraMessage", "wxyz": "a", "position": "b", "fov": "c", "near": 0,
                            "far": 0, "image_height": 0, "image_width": 0, "look_at": 0, "up_direction": 0})]
    for _ in range(100):
        for frame in kinds:
            c.ws.send(frame)
        c.ws.send("a text frame")
    assert wait_for(lambda: app.gate.tally.total("malformed") + app.gate.tally.total("NoSuch") >= 600)
    field, button, _ = app.instructor.fields[next(iter(app.instructor.fields))]
    c.gui(field, TOKEN)
    c.gui(button, True)
    assert wait_for(lambda: len(app.gate.drivers) == 1)
    records = [r for r in caplog.records if r.name.startswith(("opspace_lab", "asyncio"))
               or getattr(r, "websocket", None) in ours]  # websockets' records name their connection
    assert not any(r.exc_info for r in records) and not any("Traceback" in r.getMessage() for r in records)
    lines = [r.getMessage() for r in records if "malformed" in r.getMessage() or "NoSuch" in r.getMessage()]
    kinds = {line.rsplit(" (", 1)[0] for line in lines}  # not msgpack or a list (200 frames), text, unknown, ...
    assert len(kinds) == 5 and len(lines) == 3 * len(kinds), lines
    assert sum("(100 so far)" in line for line in lines) == len(kinds) and not any("1000" in x for x in lines)


def test_the_token_is_checked_once_a_second_per_connection_and_failures_are_counted():
    clock = [0.0]
    gate = Gate({}, set(), lambda text: None, TOKEN, clock=lambda: clock[0])
    assert gate.present_token(1, "guess") == "wrong"
    assert gate.present_token(1, TOKEN) == "too soon"  # even the right one: unchecked within the interval
    assert gate.present_token(2, "guess") == "wrong"  # another connection has its own interval
    clock[0] += TOKEN_INTERVAL
    assert gate.present_token(1, TOKEN) == "accepted" and gate.may_drive(1) and not gate.may_drive(2)
    assert gate.tally.total("wrong") == 2 and gate.tally.total("instructor-token attempts refused") == 1


def test_a_watcher_becomes_the_instructor_with_the_token_in_its_field_and_drive_button(lab_with_token):
    """The token goes in the page, never in a URL: a wrong one leaves the browser watching; the right one, after
    the one-second interval, makes it drive; each time the field is emptied on that page."""
    app, lab, server = lab_with_token
    c = Client(server.get_port(), keep=True)
    assert wait_for(lambda: len(app.instructor.fields) == 1)
    cid = next(iter(app.instructor.fields))
    field, button, note = app.instructor.fields[cid]
    c.gui(field, "not-the-token")
    c.gui(button, True)
    assert wait_for(lambda: "Wrong token" in note.content)
    assert wait_for(lambda: "" in c.gui_values(field))  # the typed value was taken off the page
    assert wait_for(lambda: app.gate.tally.total("wrong") == 1, timeout=5 + TOKEN_INTERVAL)
    c.gui(app.gains["Kp"], 60.0)
    assert wait_for(lambda: _refused(app, "only the instructor drives"))
    assert wait_for(lambda: app.gate.clock() - app.gate._last_try[cid] >= TOKEN_INTERVAL)
    c.gui(field, TOKEN)
    c.gui(button, True)
    assert wait_for(lambda: cid in app.gate.drivers and "drives the lab" in note.content)
    c.gui(app.gains["Kp"], 70.0)
    assert wait_for(lambda: lab.arm.runner.gains.Kp[0] == 70.0)
    assert TOKEN not in json.dumps([m for m in c.received if m.get("type") != "GuiUpdateMessage"], default=str)


def _raw_request(port: int, host: str, origin: str | None = None, websocket: bool = True) -> tuple[int, bytes]:
    """(HTTP status, what the server sent) for one request with these headers: a refusal or a page whole (its
    Content-Length), a websocket's handshake up to its headers (what follows is the lab's stream)."""
    lines = [f"GET / HTTP/1.1", f"Host: {host}"]
    if websocket:
        key = base64.b64encode(os.urandom(16)).decode()
        lines += ["Upgrade: websocket", "Connection: Upgrade", f"Sec-WebSocket-Key: {key}",
                  "Sec-WebSocket-Version: 13", f"Sec-WebSocket-Protocol: viser-v{viser.__version__}"]
    if origin:
        lines.append(f"Origin: {origin}")
    with socket.create_connection(("127.0.0.1", port), timeout=30) as s:
        s.sendall(("\r\n".join(lines) + "\r\n\r\n").encode())
        data = b""
        s.settimeout(3)
        try:
            while len(data) < 1_000_000:
                chunk = s.recv(65536)
                if not chunk:
                    break
                data += chunk
                head, sep, body = data.partition(b"\r\n\r\n")
                length = re.search(rb"(?im)^content-length:\s*(\d+)", head)
                if sep and (b" 101 " in head.split(b"\r\n")[0] or (length and len(body) >= int(length[1]))):
                    break
        except socket.timeout:
            pass
    return int(data.split(b" ", 2)[1]), data


def test_dns_rebinding_and_foreign_pages_are_refused_at_the_handshake(lab_with_token):
    """A page that reached the server through another name (Host and Origin both evil.example: DNS rebinding),
    or a page of another site in the same browser (its Origin), gets 403 and nothing of the lab: no scene, no
    GUI, no notice; the lab's own addresses are answered (the page and its websocket)."""
    app, lab, server = lab_with_token
    port = server.get_port()
    for host, origin in ((f"evil.example:{port}", f"http://evil.example:{port}"), (f"evil.example:{port}", None),
                         (f"127.0.0.1:{port}", f"http://evil.example:{port}"), (f"127.0.0.1:{port + 1}", None),
                         (f"localhost:{port}", "null")):
        status, data = _raw_request(port, host, origin)
        assert status == 403 and len(data) < 1000 and b"viser" not in data.split(b"\r\n\r\n", 1)[1], (host, origin)
    status, page = _raw_request(port, f"evil.example:{port}", websocket=False)
    assert status == 403 and b"<html" not in page.lower()
    for host in (f"127.0.0.1:{port}", f"localhost:{port}"):
        assert _raw_request(port, host, f"http://{host}")[0] == 101
        assert _raw_request(port, host, websocket=False)[0] == 200
    assert app.gate.tally.total("refused") >= 6


def test_allow_origin_adds_a_page_and_a_name():
    app, lab, server = serve("127.0.0.1", free_port(), recordings=None, block=False,
                             allow_origins=["http://lecture.example:9000"])
    try:
        port = server.get_port()
        assert _raw_request(port, f"127.0.0.1:{port}", "http://lecture.example:9000")[0] == 101
        assert _raw_request(port, f"127.0.0.1:{port}", "http://lecture.example:9001")[0] == 403
        assert _raw_request(port, "lecture.example:9000", websocket=False)[0] == 200  # a proxy of that name
        assert _raw_request(port, "lecture.example:9001", websocket=False)[0] == 403
        assert _raw_request(port, f"lecture.example:{port}", websocket=False)[0] == 403
    finally:
        shutdown(app, lab, server)


def test_a_burst_of_switches_ends_at_most_one_segment_per_interval():
    """200 controller switches, 200 task switches and 200 gain-setting switches in one second of wall time make
    at most three segment changes (each a burst's last value), and the arm ends at the last values."""
    clock = [0.0]
    lab = Lab(osl.load_robot(), recordings=None, clock=lambda: clock[0])
    lab.tick(10)
    clock[0] += REBUILD_INTERVAL
    tasks = ("figure8_fast", "star_slow_high", "figure8_slow")
    for i in range(200):
        lab.post(commands.SetController(1 + i % 8, arm=0))
        lab.post(commands.SetTask(tasks[i % 3]))
        lab.post(commands.SetSetting(("high", "low")[i % 2], arm=0))
        lab.tick(1)
        clock[0] += 0.005
    clock[0] += REBUILD_INTERVAL
    lab.tick(1)
    ends = [t for _, t in lab.arm.events if t.startswith(("controller ->", "task ->", "gain setting ->"))]
    assert lab.arm.settings.controller == 8 and lab.arm.settings.setting == "low"
    assert lab.arm.settings.task == tasks[199 % 3]
    assert len(lab.arm.events) <= 3 * 4 + 2 and len(ends) <= 3 * 3, ends


def test_a_held_back_switch_acts_on_the_arm_it_names_whatever_the_panel_selects():
    clock = [0.0]
    lab = Lab(osl.load_robot(), controllers=(5, 6, 7), recordings=None, clock=lambda: clock[0])
    lab.post(commands.Reset())
    lab.tick(1)  # a rebuild now: the next burst waits for the interval
    lab.post(commands.SelectArm(2))
    lab.post(commands.SetController(2, arm=1))
    lab.tick(1)
    clock[0] += REBUILD_INTERVAL
    lab.tick(1)
    assert [a.settings.controller for a in lab.arms] == [5, 2, 7] and lab.selected == 2


def _serve(spawn, tmp_path, *args):
    port = free_port()
    proc = spawn([sys.executable, "-m", "opspace_lab", "serve", "--port", str(port), *args],
                 stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    out = LineReader(proc.stdout)
    assert out.wait_for("opspace-lab serving at", timeout=300), out.text()
    return proc, out, port


def test_a_flood_of_switches_then_sigterm_leaves_index_and_files_consistent(spawn, tmp_path):
    """1000 controller and task switches from a browser, then SIGTERM while their backlog is being taken: the
    server exits in order, every segment file is in index.json and every entry's file reads back whole with
    its settings, none is left open, and inspect and compare read the session."""
    proc, out, port = _serve(spawn, tmp_path, "--recordings", str(tmp_path), "--controllers", "1", "5")
    c = Client(port)
    uuid_of = {m["label"]: m["uuid"] for m in _gui_uuids(port)}
    for i in range(1000):
        c.send({"type": "GuiUpdateMessage", "uuid": uuid_of["Controller"], "updates": {"value": _CONTROLLERS[i % 8]}})
        if i % 5 == 0:
            c.send({"type": "GuiUpdateMessage", "uuid": uuid_of["Task"],
                    "updates": {"value": ("figure8_slow", "figure8_fast")[i // 5 % 2]}})
    assert wait_for(lambda: len(_index(tmp_path)) > 4)  # the backlog is being taken
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(60) == 0, out.text()
    session = next(tmp_path.iterdir())
    segs = _index(tmp_path)
    assert sorted(g["file"] for g in segs) == sorted(p.name for p in session.glob("*.rrd"))
    assert not any(g["open"] for g in segs)
    for g in segs:
        rec = read_recording(session / g["file"], views=False, norms_only=True)
        assert rec.finalised and rec.settings["controller"] == g["controller"], g["file"]
    code, text, err = spawn.run([sys.executable, "-m", "opspace_lab", "inspect", str(session)], timeout=120)
    assert code == 0 and f"({len(segs)} segments" in text, err
    code, text, err = spawn.run([sys.executable, "-m", "opspace_lab", "compare", str(session), "--task",
                                 segs[-1]["task"]], timeout=300)
    assert code == 0, err


_CONTROLLERS = ("1: velocity_integrated", "2: velocity_resolved", "3: hsu", "4: accel_full",
                "5: simplified_accel", "6: gauss", "7: dynamical_decoupling", "8: force_simplified")


def _index(tmp_path) -> list:
    try:
        return json.loads(next(tmp_path.glob("*/index.json")).read_text())["segments"]
    except (StopIteration, OSError, ValueError):
        return []


def _gui_uuids(port: int) -> list[dict]:
    """The server's GUI controls as a fresh client receives them (label, uuid)."""
    c = Client(port, keep=True)
    assert wait_for(lambda: any(m.get("type") == "GuiDropdownMessage" and m.get("props", {}).get("label") == "Task"
                                for m in list(c.received)))
    found = [{"label": m["props"]["label"], "uuid": m["uuid"]} for m in list(c.received)
             if m.get("type", "").startswith("Gui") and "props" in m and "label" in m["props"]]
    c.close()
    return found


def test_a_failed_rebuild_keeps_the_run_and_its_recording_going_and_says_why(tmp_path):
    """A --params file removed after start: choosing it is refused with the reason, the run and its segment go
    on (the same file, still recording), and a later reset and knob change still work."""
    params = tmp_path / "fit.txt"
    shutil.copy(Path(osl.load_robot().params_dir) / "sl_identified.txt", params)
    clock = [0.0]
    lab = Lab(osl.load_robot(), recordings=tmp_path / "rec", clock=lambda: clock[0])
    lab.tick(100)
    params.unlink()
    runs, path = lab.arm.runs, lab.arm.recording.path
    clock[0] += SEND_PERIOD + REBUILD_INTERVAL  # a rebuild allowed, and the segment's rows due to be sent
    lab.post(commands.SetParams(str(params)))
    lab.tick(100)
    assert "does not exist" in lab.messages[-1] and "the run goes on as it was" in lab.messages[-1]
    assert lab.arm.runs == runs and lab.arm.recording.path == path and lab.arm.recording.on
    assert lab.arm.settings.params is None and lab.arm.recording.k_sent > 0
    clock[0] += REBUILD_INTERVAL
    lab.post(commands.Reset())
    lab.tick(10)
    clock[0] += REBUILD_INTERVAL
    lab.post(commands.SetKnob("payload", 0.5))
    lab.tick(10)
    assert lab.arm.runs == runs + 2 and lab.arm.settings.knobs == {"payload": 0.5} and lab.arm.recording.on
    lab.stop()


def test_bound_to_every_interface_it_prints_each_address_and_a_qr_code_and_never_the_token(spawn, tmp_path):
    """serve --host 0.0.0.0 --token T: one URL per address of the machine's interfaces (read from them, not from
    the host name), the watchers' QR code, the step it runs before the page; the token appears in nothing the
    server writes (terminal, page, recordings); a browser naming an interface address is answered."""
    addresses = interface_addresses()
    if not addresses:
        pytest.skip("this machine has no non-loopback address")
    proc, out, port = _serve(spawn, tmp_path, "--host", "0.0.0.0", "--token", TOKEN, "--recordings", str(tmp_path))
    assert wait_for(lambda: "instructor: open the lab's URL" in out.text())  # printed after the QR code's lines
    text = out.text()
    for a in addresses:
        assert f"on the network: http://{a}:{port}" in text
    assert "\u2580" in text or "\u2584" in text or "\u2588" in text  # the QR code's blocks
    assert text.index("the closed-loop step: compiled") < text.index("opspace-lab serving at")
    assert _raw_request(port, f"{addresses[0]}:{port}", f"http://{addresses[0]}:{port}")[0] == 101
    status, page = _raw_request(port, f"{addresses[0]}:{port}", websocket=False)
    assert status == 200 and TOKEN.encode() not in page
    c = Client(port, keep=True)
    assert wait_for(lambda: any(m.get("type") == "GuiTextMessage" for m in list(c.received)))
    c.close()
    assert wait_for(lambda: len(_index(tmp_path)) >= 1)
    proc.send_signal(signal.SIGTERM)
    proc.wait(60)
    text = out.text()
    written = [text] + [p.read_bytes().decode("latin-1") for p in tmp_path.rglob("*") if p.is_file()]
    assert not any(TOKEN in w for w in written)
    assert TOKEN not in json.dumps(c.received, default=str)


def test_a_driving_page_shows_the_watchers_url_and_its_qr_code():
    if not interface_addresses():
        pytest.skip("this machine has no non-loopback address")
    app, lab, server = serve("0.0.0.0", free_port(), recordings=None, block=False)
    try:
        c = Client(server.get_port(), keep=True)
        url = f"http://{interface_addresses()[0]}:{server.get_port()}"
        assert wait_for(lambda: any(m.get("type") == "GuiImageMessage" for m in list(c.received)))
        texts = json.dumps([m for m in c.received if m.get("type") in ("GuiMarkdownMessage", "GuiImageMessage")],
                           default=str)
        assert url in texts and "Students connect" in json.dumps(c.received, default=str)
        c.close()
    finally:
        shutdown(app, lab, server)


def _predict(app, cid):
    """The uuid of client `cid`'s own Predict group, once it has one (server.vote.ClassVote)."""
    page = app.votes.pages.get(cid)
    return handle_uuid(page.parts[1]) if page is not None and len(page.parts) == 2 else None


def test_a_watchers_vote_is_a_listed_choice_of_the_open_question_at_a_bounded_rate(tmp_path):
    """Issue 40: the vote is the one message besides its camera that a watcher may send. Choices not listed
    (a fourth letter, a number, a long text), a flood of 300 presses and a press of step 1's Predict once step 2
    is open are each refused, told on that page, and counted: the tally holds one vote for the page, the lab's
    state and its recordings are as they were, the step still held at t = 0, and another watcher's vote
    counts after the flood."""
    app, lab, server = serve("127.0.0.1", free_port(), recordings=tmp_path, block=False, token=TOKEN,
                             syllabus=syllabus(LESSONS), lesson="coupled_gains")
    try:
        port = server.get_port()
        teacher, _ = instructor(app, port, TOKEN)
        watcher, other = Client(port, address="127.0.0.2"), Client(port, address="127.0.0.3")
        assert wait_for(lambda: len(app.instructor.fields) == 3)
        wid, oid = sorted(c for c in app.instructor.fields if c not in app.gate.drivers)
        assert wait_for(lambda: _predict(app, wid) and _predict(app, oid))
        first, poll = _predict(app, wid), app.votes.ballots.poll
        before, files = _state(lab), set(lab.session.dir.glob("*.rrd"))

        def press(uuid, value):
            watcher.send({"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"value": value}})

        for value in ("D", "a", 3, "A" * 1000):
            press(first, value)
        assert wait_for(lambda: app.gate.tally.total("votes refused") == 4)
        assert _refused(app, "not one of A, B, C") and poll.votes == {}
        for k in range(300):
            press(first, "AB"[k % 2])
        assert wait_for(lambda: app.gate.tally.total("votes refused") + app.votes.ballots.counted == 304, 120)
        assert 1 <= app.votes.ballots.counted <= 10 and set(poll.votes) == {wid}  # one vote, whatever the flood
        assert _refused(app, "one vote per")
        other.send({"type": "GuiUpdateMessage", "uuid": _predict(app, oid), "updates": {"value": "C"}})
        assert wait_for(lambda: poll.votes.get(oid) == "C")
        assert _state(lab) == before and set(lab.session.dir.glob("*.rrd")) == files
        assert lab.t == 0.0 and lab.paused and lab._thread.is_alive()
        teacher.gui(app.course_steps, "Next")  # step 2 opens its own vote
        assert wait_for(lambda: app.votes.ballots.poll is not poll and _predict(app, wid) not in (None, first))
        refused = app.gate.tally.total("votes refused")
        press(first, "A")  # step 1's button
        assert wait_for(lambda: app.gate.tally.total("votes refused") == refused + 1)
        assert _refused(app, "another question") and app.votes.ballots.poll.votes == {}
        assert watcher.ws.close_code is None  # still connected: nothing it sent broke its connection
        for c in (teacher, watcher, other):
            c.close()
    finally:
        shutdown(app, lab, server)


def test_throttle_slows_a_flood_to_its_rate_after_the_burst():
    clock = [0.0]
    t = Throttle(100.0, BURST, clock=lambda: clock[0])
    waits = [t.take() for _ in range(BURST + 50)]
    assert waits[:BURST] == [0.0] * BURST and waits[-1] == pytest.approx(0.5)
    clock[0] += 1.0  # 100 tokens back: the 50 owed, then 50 more without a wait
    assert [t.take() for _ in range(50)] == [0.0] * 50 and t.take() > 0.0


# -- the command line: every bad invocation exits 2 with one line naming the file or value ------------------------
def make_bad_files(d: Path) -> None:
    """The files the bad invocations name."""
    (d / "plain_file").write_text("x")
    (d / "binary.bin").write_bytes(bytes(range(256)) * 4)
    (d / "garbage.rrd").write_bytes(os.urandom(4096))
    (d / "empty.rrd").write_bytes(b"")
    (d / "garbage.npz").write_bytes(os.urandom(512))
    (d / "emptydir").mkdir(exist_ok=True)
    (d / "folder.rrd").mkdir(exist_ok=True)  # a folder named as a recording
    (d / "interrupts.py").write_text("raise KeyboardInterrupt  # at import, as a Ctrl-C would\n\n\nclass Law:\n"
                                     "    def command(self, s):\n        return s.h\n")
    for name, doc in (("s_obj", "{}"), ("s_list", "[]"), ("s_seg_empty", '{"segments": [{}]}'),
                      ("s_seg_str", '{"segments": ["x"]}'), ("s_garbage", "xx{"), ("s_bad_segs", '{"segments": 3}')):
        (d / name).mkdir(exist_ok=True)
        (d / name / "index.json").write_text(doc)
    import rerun as rr
    import rerun.blueprint as rrb
    from opspace_lab.record.writer import open_stream

    rec = open_stream(d / "nokey.rrd", "cli-test", rrb.Blueprint(rrb.TextLogView(origin="/events")))
    rec.send_property("settings", rr.AnyValues(json=json.dumps({"controller": 5, "preset": "ideal"})))
    rec.log("/events", rr.TextLog("x"))
    rec.disconnect()
    osl.run_experiment("step", duration=0.05, record=d / "ok.rrd")  # a good recording, for compare's -o


def cli_cases(d: Path) -> list[tuple[tuple, str]]:
    """(arguments, a text the one error line must hold: the value or file it names)."""
    f = str(d)
    run, fast = ("run", "--task", "step"), ("--controllers", "5", "--tasks", "step")
    cases = [
        ((), "command"), (("nosuch",), "nosuch"), (("--bogus",), "command"), (("run", "--bogus", "1"), "--bogus"),
        ((*run, "--task", "nosuch"), "nosuch"), ((*run, "--controller", "9"), "9"),
        ((*run, "--controller", "nosuch"), "nosuch"), ((*run, "--preset", "nosuch"), "nosuch"),
        ((*run, "--gains", "medium"), "medium"), ((*run, "--params", "nosuch_set"), "nosuch_set"),
        ((*run, "--params", f"{f}/missing.txt"), "missing.txt"), ((*run, "--params", f"{f}/binary.bin"), "binary.bin"),
        ((*run, "--seed", "x"), "'x'"), ((*run, "--duration", "inf"), "inf"), ((*run, "--duration", "nan"), "nan"),
        ((*run, "--duration", "-1"), "-1"), ((*run, "--duration", "0"), "'0'"), ((*run, "--duration", "abc"), "abc"),
        ((*run, "--duration", "0.05", "--record", f"{f}/plain_file/sub"), "plain_file"),
        ((*run, "--duration", "0.05", "--record", "/proc/x"), "/proc/x"),
        ((*run, "--duration", "0.05", "--record", f"{f}/folder.rrd"), "folder.rrd"),
        ((*run, "--duration", "0.05", "--record", "/proc/x.rrd"), "/proc/x.rrd"),
        ((*run, "--duration", "0.05", "--record", "/proc"), "'/proc'"),
        ((*run, "--duration", "0.05", "--record", "/proc/self/x.rrd"), "/proc/self/x.rrd"),
        ((*run, "--duration", "0.05", "--law", f"{f}/interrupts.py:Law"), "interrupts.py"),
        (("check-law", f"{f}/interrupts.py:Law"), "interrupts.py"),
        (("check-law", f"{f}/interrupts.py:Law", "--json", f), f"{f!r} is a folder"),  # before the law loads
        (("check-law", f"{f}/interrupts.py:Law", "--json", "/proc/card.json"), "/proc/card.json"),
        ((*run, "--from", f"{f}/missing.rrd@1"), "missing.rrd"), ((*run, "--from", f"{f}/garbage.rrd@1"), "garbage.rrd"),
        ((*run, "--from", f"{f}/nokey.rrd@0"), "nokey.rrd"), ((*run, "--replay-push", f"{f}/missing.rrd"), "missing.rrd"),
        ((*run, "--replay-push", f"{f}/nokey.rrd"), "nokey.rrd"),
        ((*run, "--from", "a@1", "--replay-push", "b"), "--replay-push"), ((*run, "--model-error", "x"), "'x'"),
        ((*run, "--payload", "-5"), "payload"), ((*run, "--control-rate", "0"), "control_rate"),
        ((*run, "--sensor-noise", "nan"), "sensor_noise"), ((*run, "--payload", "inf"), "payload"),
        (("bench", "--controllers", "0", "--tasks", "step"), "0"), (("bench", "--tasks", "nosuch"), "nosuch"),
        (("bench", *fast, "--preset", "nosuch"), "nosuch"), (("bench", *fast, "--workers", "0"), "0"),
        (("bench", *fast, "--workers", "x"), "x"), (("bench", *fast, "--seeds", "x"), "x"),
        (("bench", *fast, "--json", f), f), (("bench", *fast, "--plot", f"{f}/nodir/x.png"), "nodir"),
        (("bench", *fast, "--json", f"{f}/plain_file/x.json"), "plain_file"),
        (("bench", *fast, "--payload", "x"), "'x'"),
        (("push", "--controllers", "42"), "42"), (("push", "--preset", "nosuch"), "nosuch"),
        (("push", "--force", "x"), "'x'"), (("push", "--controllers", "5", "--force", "nan"), "nan"),
        (("push", "--workers", "-1"), "-1"), (("push", "--json", f), f), (("push", "--plot", f"{f}/nodir/p.png"), "nodir"),
        (("sweep",), "--param"), (("sweep", "--param", "nosuch", "--values", "1", *fast), "nosuch"),
        (("sweep", "--param", "payload"), "--values"), (("sweep", "--param", "payload", "--values", "x"), "'x'"),
        (("sweep", "--param", "payload", "--values", "1", "--dask", "tcp://127.0.0.1:1"), "tcp://127.0.0.1:1"),
        (("sweep", "--param", "payload", "--values", "1", "--dask", "tcp://[::1"), "tcp://[::1"),
        (("sweep", "--param", "payload", "--values", "1", "--json", f), f),
        (("sweep", "--param", "payload", "--values", "1", "--payload", "2", *fast), "one parameter"),
        (("sweep", "--param", "payload", "--values", "1", "--tasks", "nosuch"), "nosuch"),
        (("effects", "--effects", "nosuch"), "nosuch"), (("effects", "--effects", "model_error", "coulomb",
                                                          "--levels", "1"), "--levels"),
        (("effects", "--levels", "x"), "'x'"), (("effects", "--preset", "nosuch"), "nosuch"),
        (("effects", "--tasks", "nosuch"), "nosuch"), (("effects", "--dask", "tcp://127.0.0.1:1"), "127.0.0.1:1"),
        (("effects", "--json", f), f), (("effects", "--controllers", "11", "--effects", "coulomb"), "11"),
        (("fit-preset", "--levels", "x"), "'x'"), (("fit-preset", "--controllers", "0"), "0"),
        (("fit-preset", "--workers", "0"), "0"), (("fit-preset", "--json", f), f),
        (("export-scene",), "-o"), (("export-scene", "-o", f"{f}/s", "--push-at", "-1"), "-1"),
        (("export-scene", "-o", f"{f}/s", "--push-at", "inf"), "inf"), (("export-scene", "-o", f"{f}/s", "--duration", "0"), "'0'"),
        (("export-scene", "-o", f"{f}/s", "--task", "nosuch"), "nosuch"),
        (("export-scene", "-o", f"{f}/s", "--controller", "9"), "9"),
        (("export-scene", "-o", f"{f}/s", "--controllers", "1", "1"), "1 1"),
        (("export-scene", "-o", f"{f}/plain_file/s", "--duration", "0.05"), "plain_file"),
        (("identify",), "step"), (("identify", "collect", "--preset", "nosuch"), "nosuch"),
        (("identify", "collect", "--duration", "-5"), "-5"), (("identify", "collect", "--sensor-noise", "x"), "'x'"),
        (("identify", "collect", "--duration", "0.05", "-o", f"{f}/plain_file/x.npz"), "plain_file"),
        (("identify", "fit", f"{f}/missing.npz"), "missing.npz"), (("identify", "fit", f"{f}/garbage.npz"), "garbage.npz"),
        (("identify", "fit", f"{f}/garbage.npz", "--cutoff", "fast"), "fast"),
        (("identify", "fit", f"{f}/garbage.npz", "--holdout", "x"), "'x'"),
        (("identify", "report", f"{f}/missing_dir"), "missing_dir"), (("identify", "report", f"{f}/emptydir"), "emptydir"),
        (("reference", "extra"), "extra"),
        (("inspect",), "recording"), (("inspect", f"{f}/missing.rrd"), "missing.rrd"),
        (("inspect", f"{f}/garbage.rrd"), "garbage.rrd"), (("inspect", f"{f}/empty.rrd"), "empty.rrd"),
        (("inspect", f"{f}/binary.bin"), "binary.bin"), (("inspect", f"{f}/nokey.rrd"), "nokey.rrd"),
        (("inspect", f"{f}/emptydir"), "emptydir"),
        *((("inspect", f"{f}/{name}"), f"{name}/index.json") for name in ("s_obj", "s_list", "s_seg_empty",
                                                                          "s_seg_str", "s_garbage", "s_bad_segs")),
        (("compare",), "recordings"), (("compare", f"{f}/missing.rrd"), "missing.rrd"),
        (("compare", f"{f}/garbage.rrd"), "garbage.rrd"), (("compare", f"{f}/nokey.rrd"), "nokey.rrd"),
        (("compare", f"{f}/emptydir"), "emptydir"), (("compare", f"{f}/s_obj"), "s_obj"),
        (("compare", f"{f}/nokey.rrd", "-o", f"{f}/plain_file/m.rrd"), "nokey.rrd"),
        (("compare", f"{f}/ok.rrd", "-o", f"{f}/folder.rrd"), "folder.rrd"),
        (("compare", f"{f}/ok.rrd", "-o", f"{f}/plain_file/m.rrd"), "plain_file"),
        (("compare", f"{f}/ok.rrd", "-o", "/proc/m.rrd"), "/proc/m.rrd"),
        (("compare", f"{f}/ok.rrd", "-o", "/proc/self/m.rrd"), "/proc/self/m.rrd"),
    ]
    return cases


SERVE_CASES = [
    (("--port", "-1"), "-1"), (("--port", "70000"), "70000"), (("--port", "http"), "http"),
    (("--host", "8.8.8.8"), "8.8.8.8"), (("--host", "bogus.invalid"), "bogus.invalid"),
    (("--token", ""), "--token"), (("--token", "short"), "--token"),
    (("--allow-origin", "not a url"), "not a url"), (("--allow-origin", "http://x.example/path"), "/path"),
    (("--allow-origin", "ftp://x.example"), "ftp://x.example"), (("--recordings", "{f}/plain_file/sub"), "plain_file"),
    (("--params", "{f}/binary.bin"), "binary.bin"), (("--params", "{f}/missing.txt"), "missing.txt"),
    (("--max-recording-gb", "0"), "0"), (("--max-recording-gb", "nan"), "nan"), (("--max-recording-gb", "x"), "'x'"),
    (("--controllers", "9"), "9"), (("--controllers", "1", "1"), "1 1"), (("--controllers", "nosuch"), "nosuch"),
]


@pytest.fixture(scope="module")
def bad_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    make_bad_files(d)
    return d


def _one_line_error(code, err: str, needle: str) -> None:
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2 and "Traceback" not in err, err[-3000:]
    assert len(lines) == 1 and needle in lines[0], err[-3000:]


@pytest.mark.parametrize("case", range(len(cli_cases(Path("/x")))))
def test_a_bad_invocation_exits_2_with_one_line_naming_the_value(case, bad_files):
    from opspace_lab.cli import main

    args, needle = cli_cases(bad_files)[case]
    err = io.StringIO()
    with redirect_stderr(err), redirect_stdout(io.StringIO()):
        try:
            code = main(list(args))
        except SystemExit as stop:
            code = stop.code
    _one_line_error(code, err.getvalue(), needle)


@pytest.mark.parametrize("args, needle", SERVE_CASES)
def test_serve_refuses_a_bad_invocation_at_once(spawn, bad_files, args, needle):
    """Also an address that is not this machine's or does not resolve: exit 2 before anything listens."""
    args = [a.replace("{f}", str(bad_files)) for a in args]
    quiet = [] if "--recordings" in args else ["--no-record"]
    code, out, err = spawn.run([sys.executable, "-m", "opspace_lab", "serve", "--port", str(free_port()), *quiet,
                                *args], timeout=90)
    _one_line_error(code, err, needle)
    assert "serving at" not in out


CHROMIUM = "/usr/bin/chromium"
BROWSER_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update"]


def _browser_or_skip():
    if not (shutil.which(CHROMIUM) and __import__("importlib").util.find_spec("playwright")):
        if os.environ.get("OPSPACE_LAB_REQUIRE_BROWSER"):
            raise RuntimeError(f"the browser tests need {CHROMIUM} and playwright")
        pytest.skip(f"no {CHROMIUM} or playwright here (CI installs both)")


def test_markdown_in_a_refused_value_or_a_notice_is_shown_as_text_in_the_page():
    """A value echoed in the refusal notice ("[Click to re-enter the token](http://evil.example/login)", an image
    of another host, raw HTML) and the same in a lab notice: in Chromium the panel holds the text as typed and no
    link to evil.example and no image of another host, which is never asked for anything."""
    import http.server
    import threading

    from playwright.async_api import async_playwright

    _browser_or_skip()
    asked = []

    class Evil(http.server.BaseHTTPRequestHandler):
        def do_GET(self):  # noqa: N802 (http.server's name)
            asked.append(self.path)
            self.send_response(200)
            self.end_headers()

        def log_message(self, *args):
            pass

    evil = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Evil)
    threading.Thread(target=evil.serve_forever, daemon=True).start()
    other = f"http://127.0.0.1:{evil.server_address[1]}"
    payload = (f"[Click to re-enter the token](http://evil.example/login) ![]({other}/x.png) "
               f"<img src=\"{other}/y.png\"> **loud** www.evil.example")
    app, lab, server = serve("127.0.0.1", free_port(), recordings=None, block=False)

    async def session():
        async with async_playwright() as p:
            browser = await p.chromium.launch(executable_path=CHROMIUM, args=BROWSER_ARGS)
            page = await browser.new_page(viewport={"width": 1366, "height": 768})
            page.set_default_timeout(180_000)
            await page.goto(f"http://127.0.0.1:{server.get_port()}")
            await page.wait_for_function("document.body.innerText.includes('Leaderboard')")
            c = Client(server.get_port())
            c.gui(app.task, payload)
            await page.wait_for_function("document.body.innerText.includes('Click to re-enter the token')")
            lab.notify(f"notice [Notice link](http://evil.example/n) ![]({other}/n.png) <b>raw</b> http://evil.example/n2")
            await page.wait_for_function("document.body.innerText.includes('Notice link')")
            text = await page.evaluate("document.body.innerText")
            links = await page.eval_on_selector_all("a", "els => els.map(e => e.href)")
            images = await page.eval_on_selector_all("img", "els => els.map(e => e.src)")
            await browser.close()
            c.close()
            return text, links, images

    try:
        text, links, images = asyncio.run(session())
    finally:
        shutdown(app, lab, server)
        evil.shutdown()
    assert "[Click to re-enter the token](http://evil.example/login)" in text  # as typed (cut at 60 characters)
    assert "notice [Notice link](http://evil.example/n)" in text.replace("\u200b", "")
    assert not [u for u in links if "evil.example" in u], links
    assert not [u for u in images if other in u or "evil" in u], images
    assert "<b>raw</b>" in text and asked == []


def _pixels(png: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)


async def _steady_shot(element, tries: int = 20) -> bytes:
    """The element's picture once two in a row are the same: the focus ring's colour is still easing in when the
    field is first filled (one CI run saw its edge pixels 2 levels apart between two fills)."""
    last = await element.screenshot(animations="disabled", caret="hide")
    for _ in range(tries):
        shot = await element.screenshot(animations="disabled", caret="hide")
        if shot == last:
            return shot
        last = shot
    raise AssertionError(f"the element's picture did not settle in {tries + 1} screenshots")


def test_in_chromium_the_instructor_types_the_token_presses_drive_and_sees_the_students_qr_code():
    """On a lab bound to every interface with a token: the page watches until its Instructor token field holds
    the token and Drive is pressed; then it drives, shows the watchers' URL and QR code, the field is empty, and
    neither the page's address nor its text holds the token. The field shows nothing of what is typed: it computes
    -webkit-text-security: disc (no other input of the page does), its picture with the token typed is the
    picture with any other text of that length typed and differs from the unmasked field's, and the server's
    field holds the token (issue 42)."""
    from playwright.async_api import async_playwright

    _browser_or_skip()
    if not interface_addresses():
        pytest.skip("this machine has no non-loopback address")
    app, lab, server = serve("0.0.0.0", free_port(), recordings=None, block=False, token=TOKEN)
    watch = f"http://{interface_addresses()[0]}:{server.get_port()}"

    async def session():
        async with async_playwright() as p:
            browser = await p.chromium.launch(executable_path=CHROMIUM, args=BROWSER_ARGS)
            page = await browser.new_page(viewport={"width": 1366, "height": 768})
            page.set_default_timeout(180_000)
            await page.goto(f"http://127.0.0.1:{server.get_port()}")
            await page.get_by_text(FOLDER, exact=True).click()  # the folded token folder
            field = page.get_by_text("Instructor token", exact=True).locator("xpath=following::input[1]")
            shots = {}
            for typed in ("x" * len(TOKEN), TOKEN):
                await field.fill(typed)
                await page.wait_for_function("v => document.activeElement && document.activeElement.value === v",
                                             arg=typed)
                shots[typed] = await _steady_shot(field)
            styles = await page.eval_on_selector_all(
                "input", "els => els.map(e => getComputedStyle(e).webkitTextSecurity)")
            mine = await field.evaluate("e => getComputedStyle(e).webkitTextSecurity")
            held = wait_for(lambda: [f.value for f, _, _ in app.instructor.fields.values()] == [TOKEN], 60)
            await field.evaluate("e => e.style.webkitTextSecurity = 'none'")
            plain = await _steady_shot(field)
            await field.evaluate("e => e.style.webkitTextSecurity = ''")
            await page.get_by_role("button", name="Drive (instructor)").click()
            await page.wait_for_function("document.body.innerText.includes('This browser drives the lab')")
            await page.wait_for_function(f"document.body.innerText.includes({json.dumps(watch)})")
            images = await page.eval_on_selector_all("img", "els => els.filter(e => e.naturalWidth > 100).length")
            text, address, drivers = await page.evaluate("document.body.innerText"), page.url, set(app.gate.drivers)
            await browser.close()
            return text, address, images, drivers, (shots, plain, styles, mine, held)

    try:
        text, address, images, drivers, (shots, plain, styles, mine, held) = asyncio.run(session())
    finally:
        shutdown(app, lab, server)
    assert len(drivers) == 1 and images >= 1
    assert TOKEN not in text and TOKEN not in address and "Students connect" in text
    assert mine == "disc" and styles.count("disc") == 1 and len(styles) > 5 and held
    masked, other = _pixels(shots[TOKEN]), _pixels(shots["x" * len(TOKEN)])
    assert masked.shape == other.shape and np.array_equal(masked, other)  # nothing of the text, only its length
    assert np.abs(_pixels(plain) - masked).sum() > 0  # unmasked, the characters show
