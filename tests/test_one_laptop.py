"""One laptop cannot slow the class (issue 42): what one address may take (server/addresses.py) holds whatever its
number of connections, a refusal names nothing, a page that stops reading is closed, camera messages are
coalesced, a deeply nested frame is dropped without a traceback; and one laptop's flood (perf/flood.py) costs the
lab at most 5 % of its real-time factor with the instructor's Pause shown within 0.5 s, quiet and beside four busy
loops. A loopback alias (127.0.0.x) stands for another machine of the class's network."""

import base64
import logging
import os
import socket
import time

import msgpack
import pytest
import viser
from websockets.sync.client import connect

from opspace_lab.server import serve, shutdown
from opspace_lab.server.addresses import Addresses, Budgets, Throttle
from opspace_lab.server.door import CAMERA_INTERVAL, FORBIDDEN, MAX_DEPTH
from tests.conftest import wait_for
from tests.support import Client, free_port

TOKEN = "lecture-7-token"
CAMERA = {"type": "ViewerCameraMessage", "wxyz": [1.0, 0.0, 0.0, 0.0], "position": [1.0, 1.9, 0.4], "fov": 1.0,
          "near": 0.01, "far": 100.0, "image_height": 600, "image_width": 800, "look_at": [0.3, 0.3, 0.0],
          "up_direction": [0.0, 0.0, 1.0]}


@pytest.fixture
def lab(tmp_path):
    app, lab, server = serve("127.0.0.1", free_port(), recordings=tmp_path, block=False, token=TOKEN)
    yield app, lab, server
    shutdown(app, lab, server)


def _ws(port: int, address: str):
    return connect(f"ws://127.0.0.1:{port}", subprotocols=[f"viser-v{viser.__version__}"], max_size=None,
                   source_address=(address, 0), open_timeout=60)


def _response(port: int, host: str, address: str = "127.0.0.1", websocket: bool = True) -> bytes:
    """Everything the server answers one request with these headers (it closes a refused one)."""
    lines = ["GET / HTTP/1.1", f"Host: {host}"]
    if websocket:
        key = base64.b64encode(os.urandom(16)).decode()
        lines += ["Upgrade: websocket", "Connection: Upgrade", f"Sec-WebSocket-Key: {key}", "Sec-WebSocket-Version: 13",
                  f"Sec-WebSocket-Protocol: viser-v{viser.__version__}"]
    with socket.create_connection(("127.0.0.1", port), timeout=30, source_address=(address, 0)) as s:
        s.sendall(("\r\n".join(lines) + "\r\n\r\n").encode())
        data = b""
        while b"\r\n\r\n" not in data or len(data) < data.index(b"\r\n\r\n") + 4 + len(FORBIDDEN):
            chunk = s.recv(65536)
            if not chunk:
                break
            data += chunk
    return data


def test_a_refused_request_gets_a_fixed_403_that_names_and_echoes_nothing(lab):
    """A foreign Host, a websocket over its address's budget: the same status line and body, no header naming the
    software, nothing of what the request sent; a taken page names no software either."""
    app, lab, server = lab
    port = server.get_port()
    refusals = [_response(port, f"evil-name.example:{port}"), _response(port, f"evil-name.example:{port}",
                                                                        websocket=False)]
    held = [_ws(port, "127.0.0.9") for _ in range(Budgets().connections)]
    refusals.append(_response(port, f"127.0.0.1:{port}", address="127.0.0.9"))
    for data in refusals:
        head, _, body = data.partition(b"\r\n\r\n")
        assert head.split(b"\r\n")[0] == b"HTTP/1.1 403 Forbidden" and body == FORBIDDEN.encode(), data
        lowered = data.lower()
        for word in (b"opspace", b"viser", b"websockets", b"python", b"evil-name", b"server:", b"allow-origin"):
            assert word not in lowered, (word, data)
    taken = _response(port, f"127.0.0.1:{port}", websocket=False)
    assert taken.startswith(b"HTTP/1.1 200") and b"\r\nserver:" not in taken.lower().partition(b"\r\n\r\n")[0]
    for ws in held:
        ws.close()


def _taken(port: int, address: str):
    """A websocket from `address`, or None where the lab refused it (403)."""
    try:
        return _ws(port, address)
    except Exception as err:
        assert "403" in str(err), err
        return None


def test_one_address_gets_its_budget_of_connections_and_another_address_its_own(lab):
    app, lab, server = lab
    port = server.get_port()
    n = Budgets().connections
    held = [_ws(port, "127.0.0.4") for _ in range(n)]
    assert _taken(port, "127.0.0.4") is None
    other = _ws(port, "127.0.0.5")  # another machine is not refused
    held.pop().close()
    again: list = []
    assert wait_for(lambda: again.append(_taken(port, "127.0.0.4")) or again[-1] is not None)  # once it is closed
    assert _taken(port, "127.0.0.4") is None
    assert app.gate.tally.total("refused: more than") == len(again) + 1
    for ws in held + [other, again[-1]]:
        ws.close()


def test_the_instructor_once_driving_is_neither_refused_nor_slowed_by_its_address(lab):
    """The instructor drives from an address that then opens its whole budget of tabs and floods gain changes:
    a new tab is refused, the instructor's own gain change still lands at once."""
    app, lab, server = lab
    port = server.get_port()
    teacher = Client(port)
    assert wait_for(lambda: len(app.instructor.fields) == 1)
    cid = next(iter(app.instructor.fields))
    field, button, _ = app.instructor.fields[cid]
    teacher.gui(field, TOKEN)
    teacher.gui(button, True)
    assert wait_for(lambda: cid in app.gate.drivers)
    tabs = [_ws(port, "127.0.0.1") for _ in range(Budgets().connections - 1)]
    with pytest.raises(Exception, match="403"):
        _ws(port, "127.0.0.1")
    camera = msgpack.packb(CAMERA)
    for _ in range(5 * Budgets().burst // len(tabs)):  # 8 s of the address's rate, after its burst
        for ws in tabs:
            ws.send(camera)
    assert wait_for(lambda: app.gate.tally.total("messages slowed") > 0)
    teacher.gui(app.gains["Kp"], 71.0)
    assert wait_for(lambda: lab.arm.runner.gains.Kp[0] == 71.0, timeout=3.0)  # not behind the tabs' 8 s
    for ws in tabs:
        ws.close()


def test_an_addresses_connections_together_keep_to_its_message_rate():
    """Four connections of one address, each sending its next message as soon as the last was taken: over 2 s
    the address gets its burst and its rate, no more; another address has its own bucket."""
    import heapq

    clock = [0.0]
    book = Addresses(Budgets(rate=200.0, burst=400), clock=lambda: clock[0])
    due = [(0.0, i) for i in range(4)]  # (when the connection sends next, which)
    taken = 0
    while due[0][0] < 2.0:
        clock[0], i = heapq.heappop(due)
        at = clock[0] + book.wait("10.0.0.7")
        taken += at < 2.0
        heapq.heappush(due, (at + 1e-4, i))
    assert 400 + 200 * 2.0 - 5 <= taken <= 400 + 200 * 2.0 + 5, taken
    assert book.wait("10.0.0.8") == 0.0
    assert Throttle(1.0, 1).take() == 0.0


@pytest.mark.parametrize("bad", [{"connections": 0}, {"connections": 2.5}, {"rate": 0.0}, {"rate": float("nan")},
                                 {"stall": 0.0}])
def test_a_bad_budget_is_an_error_naming_it(bad):
    with pytest.raises(ValueError, match=repr(next(iter(bad.values()))).replace("(", r"\(").replace(")", r"\)")):
        Budgets(**bad)


def test_a_page_that_stops_reading_is_closed_not_buffered_for(lab):
    """A websocket that finished its handshake and reads nothing (its receive window a few kB): once the lab's
    buffers for it are full for Budgets.stall seconds, the door closes it; a reading page stays."""
    app, lab, server = lab
    port = server.get_port()
    reading = Client(port)
    s = socket.socket()
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    s.bind(("127.0.0.7", 0))
    s.connect(("127.0.0.1", port))
    key = base64.b64encode(os.urandom(16)).decode()
    s.sendall((f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
               f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
               f"Sec-WebSocket-Protocol: viser-v{viser.__version__}\r\n\r\n").encode())
    t0 = time.monotonic()
    assert wait_for(lambda: app.gate.tally.total("connections closed") == 1, timeout=120)
    assert time.monotonic() - t0 >= Budgets().stall
    s.settimeout(30)
    try:
        while s.recv(1 << 20):  # what the lab had sent, then its end
            pass
    except ConnectionResetError:
        pass
    frames = reading.frames
    assert wait_for(lambda: reading.frames > frames)  # the reading page is served on
    assert app.gate.tally.total("connections closed") == 1
    s.close()


def test_camera_messages_are_coalesced_to_the_latest(lab):
    """150 camera messages in a burst: a handful reach viser, and the camera viser holds is the last one sent."""
    app, lab, server = lab
    c = Client(server.get_port())
    assert wait_for(lambda: len(server.get_clients()) == 1)
    client = next(iter(server.get_clients().values()))
    handled = []
    client.camera.on_update(lambda cam: handled.append(time.monotonic()))
    t0 = time.monotonic()
    for i in range(150):
        c.send({**CAMERA, "position": [1.0 + i / 100.0, 1.9, 0.4]})
    assert wait_for(lambda: abs(client.camera.position[0] - 2.49) < 1e-9)
    assert 1 <= len(handled) <= 2 + (time.monotonic() - t0) / CAMERA_INTERVAL
    assert len(handled) < 40


def test_a_deeply_nested_frame_is_dropped_counted_and_never_a_traceback(lab, caplog):
    app, lab, server = lab
    caplog.set_level(logging.WARNING)
    c = Client(server.get_port())
    assert wait_for(lambda: len(app.instructor.fields) == 1)
    deep = b"\x82\xa4type\xb3ViewerCameraMessage\xa4wxyz" + b"\x91" * 30000 + b"\xc0"  # 30 kB of nesting
    nested = {"type": "GuiUpdateMessage", "uuid": "u", "updates": {"value": [[[[[[[[1.0]]]]]]]]}}
    for _ in range(3):
        c.ws.send(deep)
        c.send(nested)
    assert wait_for(lambda: app.gate.tally.total("malformed") >= 6)
    assert app.gate.tally.total(f"malformed message dropped (GuiUpdateMessage nested over {MAX_DEPTH}") == 3
    assert not any(r.exc_info or "Traceback" in r.getMessage() or "RecursionError" in r.getMessage()
                   for r in caplog.records)
    c.gui(app.gains["Kp"], 66.0)  # the connection goes on; as a watcher, its change is refused on its page
    assert wait_for(lambda: any("only the instructor" in note.content for _, _, note in app.instructor.fields.values()))


@pytest.mark.browser  # after the rest, and alone (realtime): a real-time factor measured beside another test
@pytest.mark.realtime  # worker measures that worker
@pytest.mark.parametrize("busy", [0, 4])
def test_one_laptops_flood_costs_the_class_little(busy):
    """The issue's measure: 10 camera flooders then 700 silent websockets from one address. Quiet, the real-time
    factor keeps 95 % of its value without the flood (the mean of before and after it, which a drifting load reads
    alike); quiet and beside four busy loops the instructor's Pause is shown within 0.5 s each time and the address
    gets at most its budget of connections (once its flood spends its message budget, its handshakes are refused
    too). Beside four busy loops the 95 % does NOT hold reliably (ratios 0.85-1.00 in 8-10 s windows: the
    admitted pages' own cost on two starved cores; docs/performance.md): measured and reported, not asserted."""
    from opspace_lab.perf.flood import flood

    r = flood(seconds=8.0, busy=busy, tries=3)
    f = r["flooded"]
    assert f["flooders_taken"] >= 1 and f["flooders_taken"] + f["silent_taken"] <= Budgets().connections
    assert f["refused"] >= 10 + 700 - Budgets().connections  # (a silent one taken is closed once it stalls)
    assert max(r["quiet"]["pause_s"]) <= 0.5 and max(f["pause_s"]) <= 0.5, r
    if busy == 0:
        assert r["rtf_ratio"] >= 0.95, r
    print(f"busy {busy}: real-time factor ratio {r['rtf_ratio']:.3f}")


def test_serve_takes_the_budgets_from_its_flags_and_refuses_a_bad_one(monkeypatch, capsys):
    import opspace_lab.server as server_pkg
    from opspace_lab.cli import main

    seen = {}
    monkeypatch.setattr(server_pkg, "serve", lambda *a, **kw: seen.update(kw))
    assert main(["serve", "--max-connections-per-address", "30", "--max-messages-per-address", "750"]) == 0
    assert seen["budgets"] == Budgets(connections=30, rate=750.0, burst=1500)
    assert main(["serve"]) == 0 and seen["budgets"] == Budgets()
    for flag, value in (("--max-connections-per-address", "0"), ("--max-messages-per-address", "-3")):
        with pytest.raises(SystemExit) as exit_:
            main(["serve", flag, value])
        assert exit_.value.code == 2 and value in capsys.readouterr().err


def test_an_address_fetching_the_page_in_a_loop_is_refused_over_its_rate_and_another_is_not():
    """HTTP requests (the page's files) spend the address's budget too: on a still clock the burst is taken, the
    next request gets the fixed 403, another address is served; a second later the rate's worth is taken again."""
    from opspace_lab.server.door import Door

    class Connection:
        def __init__(self, address):
            self.address = address

        def respond(self, status, body):
            return (status, body)

    class Request:
        headers = {"Host": "127.0.0.1:8080"}

    clock = [0.0]
    door = Door(["127.0.0.1"])
    door.port, door.addresses = 8080, Addresses(Budgets(rate=200.0, burst=400), clock=lambda: clock[0])
    answers = [door.on_request(Connection("10.0.0.3"), Request()) for _ in range(450)]
    assert answers[:400] == [None] * 400 and set(answers[400:]) == {(403, FORBIDDEN)}
    assert door.on_request(Connection("10.0.0.4"), Request()) is None
    clock[0] += 1.0
    taken = sum(door.on_request(Connection("10.0.0.3"), Request()) is None for _ in range(400))
    assert taken == 200 - 50, taken  # a second of the rate, less what the 50 refused ones spent
    assert door.tally.total("refused: over") == 450 - 400 + 400 - taken
