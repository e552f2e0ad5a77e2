"""One laptop against the class (issue 42; the budgets: server/addresses.py, docs/deployment.md): `python -m
opspace_lab.perf flood` serves a lab with an instructor token, an instructor's connection that drives, and measures
the lab's real-time factor and the instructor's Pause round trip (the Pause pressed until the page's status line says
"Paused") without and then with one laptop (laptop.py, its own process at another address and at nice 19:
another machine's CPU is not the lab's) holding 10 camera flooders and 700 silent websockets; `--busy N` runs N
busy loops beside it all. `churn` measures the server's threads and memory after clients come and go."""

from __future__ import annotations

import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from .procfs import rss_mb

LAPTOP = Path(__file__).with_name("laptop.py")
TOKEN = "flood-probe-token"
PAUSED = "Paused;"  # what the status line says of a paused lab (live/pacing.py)


def _decode(frame: bytes) -> list[dict]:
    """A viser server frame: [u64 inner length][u64 zstd length][zstd(msgpack)] with its "messages"."""
    import msgpack
    import zstandard

    n, z = int.from_bytes(frame[:8], "little"), int.from_bytes(frame[8:16], "little")
    inner = zstandard.ZstdDecompressor().decompress(frame[16:16 + z], max_output_size=n)
    return msgpack.unpackb(inner, strict_map_key=False).get("messages", [])


class Instructor:
    """The instructor's page in viser's protocol: presents the token, then presses Pause and Resume and times
    each until the status line (uuid `status`) shows it."""

    def __init__(self, port: int, app, address: str = "127.0.0.1"):
        import msgpack
        import viser
        from websockets.sync.client import connect
        from websockets.typing import Subprotocol

        from ..server._viser_compat import handle_uuid

        self.app, self.uuid, self.pack = app, handle_uuid, msgpack.packb
        self.status_uuid, self.text, self.seen = handle_uuid(app.status), "", threading.Condition()
        before = set(app.instructor.fields)
        self.ws = connect(f"ws://127.0.0.1:{port}", subprotocols=[Subprotocol(f"viser-v{viser.__version__}")],
                          max_size=None, source_address=(address, 0))
        threading.Thread(target=self._read, daemon=True).start()
        self._send({"type": "ViewerCameraMessage", "wxyz": [1.0, 0, 0, 0], "position": [1.0, 1.9, 0.4],
                    "fov": 1.0, "near": 0.01, "far": 100.0, "image_height": 600, "image_width": 800,
                    "look_at": [0.3, 0.3, 0], "up_direction": [0, 0, 1]})
        self.client_id = _until(lambda: next(iter(set(app.instructor.fields) - before), None))
        field, button, _ = app.instructor.fields[self.client_id]
        self.gui(field, TOKEN)
        self.gui(button, True)
        if _until(lambda: self.client_id in app.gate.drivers or None) is None:
            raise RuntimeError("the instructor's connection was not made a driver")
        self.buttons = next(h for c, h in app._handles if c.key == "run_buttons")

    def _send(self, message: dict) -> None:
        self.ws.send(self.pack(message))

    def gui(self, handle, value) -> None:
        self._send({"type": "GuiUpdateMessage", "uuid": self.uuid(handle), "updates": {"value": value}})

    def _read(self) -> None:
        try:
            while True:
                frame = self.ws.recv()
                for m in _decode(frame) if isinstance(frame, bytes) else ():
                    text = m.get("updates", {}).get("_markdown")  # a markdown's content, as viser sends it
                    if m.get("type") == "GuiUpdateMessage" and m.get("uuid") == self.status_uuid and text:
                        with self.seen:
                            self.text = text
                            self.seen.notify_all()
        except Exception:  # closed
            pass

    def press(self, button: str, shown, timeout: float = 30.0) -> float:
        """Seconds from pressing `button` until the status line satisfies `shown` (nan: not within timeout)."""
        t0 = time.monotonic()
        self.gui(self.buttons, button)
        with self.seen:
            ok = self.seen.wait_for(lambda: shown(self.text), timeout)
        return time.monotonic() - t0 if ok else float("nan")

    def pause_round_trips(self, tries: int) -> list[float]:
        """The Pause's round trips [s], each followed by a Resume (waited for, not counted)."""
        out = []
        for _ in range(tries):
            out.append(self.press("Pause", lambda text: PAUSED in text))
            self.press("Resume", lambda text: PAUSED not in text)
            time.sleep(0.3)
        return out

    def close(self) -> None:
        self.ws.close()


def _until(value, timeout: float = 60.0):
    """value() once it is not None, polled; None after timeout."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        v = value()
        if v is not None:
            return v
        time.sleep(0.02)
    return None


def _rtf(lab, seconds: float) -> float:
    s0, w0 = lab.snapshot().t, time.monotonic()
    time.sleep(seconds)
    return (lab.snapshot().t - s0) / (time.monotonic() - w0)


def _spawn(cmd: list[str]) -> subprocess.Popen:
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                            start_new_session=True)


def _kill(procs) -> None:
    import os
    import signal

    for p in procs:
        try:
            os.killpg(p.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        p.wait()


def flood(seconds: float = 10.0, busy: int = 0, flooders: int = 10, silent: int = 700, tries: int = 5,
          address: str = "127.0.0.2", budgets=None) -> dict:
    """The lab's real-time factor over `seconds` and the instructor's Pause round trips, without and then with
    the laptop at `address` (`flooders` camera flooders, then `silent` silent websockets), beside `busy` loops,
    and the real-time factor again once the laptop is gone: rtf_ratio is the flooded one over the mean of the two
    without it (a machine whose load drifts over the run reads the same before and after)."""
    import viser

    from ..server import serve, shutdown
    from .live import _free_port

    port = _free_port()
    procs: list[subprocess.Popen] = []
    with tempfile.TemporaryDirectory() as tmp:
        app, lab, server = serve("127.0.0.1", port, recordings=tmp, block=False, token=TOKEN, budgets=budgets)
        try:
            teacher = Instructor(port, app)
            procs += [_spawn([sys.executable, "-c", "while True: pass"]) for _ in range(busy)]
            time.sleep(2.0)
            before = _rtf(lab, seconds)
            quiet = {"rtf": before, "pause_s": teacher.pause_round_trips(tries)}
            # at nice 19: the laptop is another machine, its own CPU is not the lab's (perf live's pages are too)
            laptop = _spawn(["nice", "-n", "19", sys.executable, str(LAPTOP), str(port), address,
                             f"viser-v{viser.__version__}", str(flooders), str(silent)])
            procs.append(laptop)
            ready = (laptop.stdout.readline() if laptop.stdout else "").split()
            if ready[:1] != ["ready"]:
                raise RuntimeError(f"the laptop did not start: {ready!r}")
            time.sleep(2.0)
            flooded = {"rtf": _rtf(lab, seconds), "pause_s": teacher.pause_round_trips(tries),
                       "flooders_taken": int(ready[1]), "silent_taken": int(ready[2]),
                       "refused": app.gate.tally.total("refused"), "closed": app.gate.tally.total("connections closed"),
                       "threads": threading.active_count()}
            _kill([laptop])
            time.sleep(2.0)
            after = _rtf(lab, seconds)  # the machine's drift over the run, read beside the flood's cost
            teacher.close()
        finally:
            _kill(procs)
            shutdown(app, lab, server)
    return {"quiet": quiet, "flooded": flooded, "after": after, "busy": busy, "flooders": flooders,
            "silent": silent, "rtf_ratio": float(flooded["rtf"]) / (0.5 * (before + after)), "seconds": seconds}


def churn(clients: int = 30, seconds: float = 150.0, rest: float | None = None, rounds: int = 2) -> dict:
    """The server's threads and memory at start, after each of `rounds` churns (`clients` websocket clients
    connecting, sending their camera and leaving, over and over for `seconds`), and `rest` s after the last
    (default: as long as a round, at most 40 s)."""
    rest = min(40.0, seconds) if rest is None else rest
    import viser
    from websockets.sync.client import connect
    from websockets.typing import Subprotocol

    from ..server import serve, shutdown
    from .laptop import CAMERA
    from .live import _free_port

    port = _free_port()
    marks = []
    app, lab, server = serve("127.0.0.1", port, recordings=None, block=False)
    try:
        time.sleep(2.0)
        marks.append(("start", threading.active_count(), rss_mb()))

        def one(i: int, until: float) -> None:
            while time.monotonic() < until:
                try:
                    with connect(f"ws://127.0.0.1:{port}", subprotocols=[Subprotocol(f"viser-v{viser.__version__}")],
                                 max_size=None, source_address=(f"127.0.1.{i % 250 + 1}", 0)) as ws:
                        ws.send(CAMERA)
                        for _ in range(3):
                            ws.recv(timeout=10)
                except Exception:
                    time.sleep(0.1)

        for r in range(rounds):
            until = time.monotonic() + seconds
            workers = [threading.Thread(target=one, args=(i, until), daemon=True) for i in range(clients)]
            for w in workers:
                w.start()
            for w in workers:
                w.join()
            _until(lambda: True if not server.get_clients() else None, 30.0)
            marks.append((f"after churn {r + 1}", threading.active_count(), rss_mb()))
        time.sleep(rest)
        marks.append((f"{rest:g} s later", threading.active_count(), rss_mb()))
    finally:
        shutdown(app, lab, server)
    return {"clients": clients, "seconds": seconds, "marks": marks}
