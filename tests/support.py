"""Helpers that several test modules share (a test module never imports another: tests/test_layout.py checks it):
a free port, a minimal viser websocket client, a hand-driven clock, a merged recording's series."""

import socket
import threading

import msgpack
import numpy as np
import viser
import zstandard
from websockets.sync.client import connect

from opspace_lab.server._viser_compat import handle_uuid


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def decode(frame: bytes) -> list[dict]:
    """A server frame: [u64 inner length][u64 zstd length][zstd(msgpack)], whose "messages" are dicts."""
    n, z = int.from_bytes(frame[:8], "little"), int.from_bytes(frame[8:16], "little")
    inner = zstandard.ZstdDecompressor().decompress(frame[16:16 + z], max_output_size=n)
    return msgpack.unpackb(inner, strict_map_key=False).get("messages", [])


class Client:
    """A minimal viser client: the camera message first (only then is it a client), then GUI and drag messages."""

    def __init__(self, port: int, keep: bool = False, headers: dict | None = None, address: str = "127.0.0.1"):
        """keep: decode and keep every message the server sends (GuiUpdateMessage and the rest); address: the
        source address (a loopback alias, 127.0.0.x, stands for another machine of the class)."""
        self.ws = connect(f"ws://127.0.0.1:{port}", subprotocols=[f"viser-v{viser.__version__}"], max_size=None,
                          additional_headers=headers, source_address=(address, 0))
        self.frames = 0
        self.keep = keep
        self.received: list[dict] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        self.send({"type": "ViewerCameraMessage", "wxyz": [1.0, 0, 0, 0], "position": [1.0, 1.9, 0.4], "fov": 1.0,
                   "near": 0.01, "far": 100.0, "image_height": 600, "image_width": 800, "look_at": [0.3, 0.3, 0],
                   "up_direction": [0, 0, 1]})

    def _read(self):
        try:
            while True:
                frame = self.ws.recv()
                self.frames += 1
                if self.keep:
                    self.received.extend(decode(frame))
        except Exception:
            pass

    def gui_values(self, handle) -> list:
        """The values the server has sent this client for `handle` (GuiUpdateMessages), in order."""
        uuid = handle_uuid(handle)
        return [m["updates"]["value"] for m in list(self.received)
                if m.get("type") == "GuiUpdateMessage" and m.get("uuid") == uuid and "value" in m.get("updates", {})]

    def send(self, msg: dict) -> None:
        self.ws.send(msgpack.packb(msg))

    def gui(self, handle, value) -> None:
        self.send({"type": "GuiUpdateMessage", "uuid": handle_uuid(handle), "updates": {"value": value}})

    def drag(self, phase: str, node: str, start, end, instance: int | None = None) -> None:
        self.send({"type": "SceneNodeDragMessage", "phase": phase, "name": node, "instance_index": instance,
                   "start_position": list(map(float, start)), "start_screen_pos": [400.0, 300.0],
                   "end_position": list(map(float, end)), "end_screen_pos": [420.0, 300.0], "button": "left",
                   "modifier": None, "owner": ""})

    def close(self):
        self.ws.close()


class Clock:
    """A clock the test sets by hand (`clock.t = ...`): what a LiveLab reads as wall time."""

    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def tick(lab, clock: Clock, seconds: float) -> None:
    """Run a Lab on a hand-set clock for `seconds` of its wall time: 0.1 s ticks of 108 steps (real time)."""
    for _ in range(int(seconds * 10)):
        clock.t += 0.1
        lab.tick(108)


def merged_series(path):
    """entity -> (t, values) and entity -> its SeriesLines (names, colors) of a merged file."""
    from rerun.chunk import RrdReader

    reader = RrdReader(str(path))
    series, styles = {}, {}
    for ch in reader.stream(store=reader.recordings()[0]):
        rb = ch.to_record_batch()
        names = rb.schema.names
        if "Scalars:scalars" in names:
            t = rb.column("sim_time").cast("int64").to_numpy() * 1e-9
            v = np.array(rb.column("Scalars:scalars").to_pylist())[:, 0]
            series.setdefault(ch.entity_path, []).append((t, v))
        if "SeriesLines:names" in names:
            styles[ch.entity_path] = (rb.column("SeriesLines:names").to_pylist()[0][0],
                                      rb.column("SeriesLines:colors").to_pylist()[0][0])
    return {e: (np.concatenate([a for a, _ in x]), np.concatenate([b for _, b in x])) for e, x in series.items()}, \
        styles


async def until(cond, timeout_s: float = 180.0) -> bool:
    """In a browser test's event loop: wait until cond() holds, True, or timeout_s of the loop's time passes."""
    import asyncio

    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout_s
    while not cond():
        if loop.time() > deadline:
            return False
        await asyncio.sleep(0.05)
    return True


def rerun_web(spawn, path) -> str:
    """rerun's web viewer (`rerun --serve-web`, the installed rerun-sdk's command) serving one file, started with
    `spawn` (the conftest fixture); the URL a browser opens, once the viewer answers."""
    import subprocess
    import sys
    import time
    import urllib.request
    from pathlib import Path

    web, grpc = free_port(), free_port()
    proc = spawn([str(Path(sys.executable).with_name("rerun")), "--serve-web", "--bind", "127.0.0.1",
                  "--web-viewer-port", str(web), "--port", str(grpc), str(path)],
                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while True:
        try:
            urllib.request.urlopen(f"http://127.0.0.1:{web}", timeout=2)
            break
        except OSError:
            assert proc.poll() is None and time.monotonic() < deadline, "rerun --serve-web did not start"
            time.sleep(0.2)
    return f"http://127.0.0.1:{web}/?url=rerun%2Bhttp://127.0.0.1:{grpc}/proxy"


def instructor(app, port: int, token: str, timeout: float = 120.0) -> tuple["Client", int]:
    """A client (keeping what it receives) that enters the instructor token in its own field and presses Drive,
    once it drives: (the client, its client id)."""
    import time

    before = set(app.instructor.fields)
    client = Client(port, keep=True)
    deadline = time.monotonic() + timeout
    while not set(app.instructor.fields) - before and time.monotonic() < deadline:
        time.sleep(0.02)
    (cid,) = set(app.instructor.fields) - before
    field, button, _ = app.instructor.fields[cid]
    client.gui(field, token)
    client.gui(button, True)
    while cid not in app.gate.drivers and time.monotonic() < deadline:
        time.sleep(0.02)
    assert cid in app.gate.drivers, "the instructor's token was not taken"
    return client, cid


def mujoco_m_j(model, data, site_id: int):
    """MuJoCo's own M (nv, nv) and the site's Jacobian (6, nv), rows [linear; angular], at data's present state (the
    caller set qpos and ran mj_forward)."""
    import mujoco

    M = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, M)
    jp, jr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    mujoco.mj_jacSite(model, data, jp, jr, site_id)
    return M, np.vstack((jp, jr))


async def shows(page, text: str, seconds: float = 120.0) -> None:
    """In a browser test: wait until the page's text holds `text` (the panel's markdown is rendered in pieces)."""
    import asyncio

    loop = asyncio.get_running_loop()
    end = loop.time() + seconds
    while loop.time() < end:
        if text in await page.evaluate("() => document.body.innerText"):
            return
        await page.wait_for_timeout(250)
    shown = (await page.evaluate("() => document.body.innerText"))[:1500]
    raise AssertionError(f"the page never showed {text!r}; it shows {shown!r}")
