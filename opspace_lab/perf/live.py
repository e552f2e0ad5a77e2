"""The served lab under clients: its real-time factor and CPU with headless browsers (`live`) and with many
websocket clients changing a gain (`load`)."""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

from .procfs import cpu_ticks, descendants, lower, rss_mb

PAGES = Path(__file__).with_name("pages.py")  # run as a script: the browsers' process loads nothing of the lab


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def browser_command(browsers: int, port: int, priority: str) -> list[str]:
    """The command that runs the headless pages. priority "low": at nice 19 and, where setpriv is there, without
    the right to raise it again (Chromium, run as root, lifts its GPU and compositor threads to nice -8 above the
    lab): the pages take what the lab leaves, as a class's browsers do on their own machines. "chromium": as
    Chromium sets itself, the worst case of one machine serving and rendering."""
    import shutil

    cmd = [sys.executable, str(PAGES), str(port), str(browsers)]
    if priority == "chromium":
        return cmd
    cmd = ["nice", "-n", "19", *cmd]
    if shutil.which("setpriv"):
        cmd = ["setpriv", "--bounding-set", "-sys_nice", "--inh-caps", "-sys_nice", *cmd]
    return cmd


def _stop_pages(pages) -> None:
    """End the pages' process, and the browsers with it (their own process group)."""
    import signal
    import subprocess

    pages.terminate()
    try:
        pages.wait(timeout=10)
    except subprocess.TimeoutExpired:
        pass
    try:
        os.killpg(pages.pid, signal.SIGKILL)  # the browsers with it
    except ProcessLookupError:
        pass
    pages.wait()


def add_twins(lab) -> None:
    """An unpushed copy of each arm (a classroom's ghost twin): a Runner of the arm's settings, stepped in the
    simulation thread right after its arm, as many physics steps as the arm took, with a log of its own (nothing
    records it)."""
    from ..run.runner import StepLog

    for arm in lab.arms:
        twin, log, run = arm._runner(None), StepLog(8192, arm.robot.n), arm.run

        def both(steps, realtime=False, run=run, twin=twin, log=log):
            taken, message = run(steps, realtime)
            step = twin.step
            for _ in range(taken):
                if step(log, twin.k % 8192)[0]:
                    twin.reset()
            return taken, message

        arm.run = both


PROBE_STEPS = 100  # bare mj_steps the probe times each PROBE_PERIOD, in the simulation thread
PROBE_PERIOD = 1.0  # [s] wall


def add_probe(lab) -> list[float]:
    """A bare mj_step timer in the simulation thread: every PROBE_PERIOD, after a tick, PROBE_STEPS bare mj_steps of
    a private MjData of the first arm's model, timed with the thread's CPU clock (the list returned gets one
    cost [s] a step per probe). What a plant-step costs the lab, read in these units, is a ratio that the machine's
    speed (which moves from minute to minute here) mostly cancels out of, as bench --perf's do. The probe's own
    cost (about 0.1 % of a core) is in the server's CPU."""
    import mujoco

    model = lab.arms[0].runner.sim.model
    data, costs, tick, due = mujoco.MjData(model), [], lab.tick, [time.monotonic()]

    def probed(*args, **kwargs):
        out = tick(*args, **kwargs)
        if time.monotonic() >= due[0]:
            due[0] += PROBE_PERIOD
            t0 = time.thread_time()
            for _ in range(PROBE_STEPS):
                mujoco.mj_step(model, data)
            costs.append((time.thread_time() - t0) / PROBE_STEPS)
        return out

    lab.tick = probed
    return costs


def live_rtf(browsers: int = 1, seconds: float = 15.0, record: bool = True, arms: int = 1,
             browser_priority: str = "low", warmup: float = 10.0, controllers=None, twins: bool = False,
             physics: bool = False) -> dict:
    """The browser lab's real-time factor and the server process's CPU use with `browsers` headless Chromium
    pages connected (Debian's /usr/bin/chromium through playwright, driven from a process of their own, as a
    class's browsers would be) and recording on; arms > 1: side by side, one arm per controller 1..arms. rtf: sim
    time over wall time, over `seconds` after `warmup` seconds with the pages connected; speed: the clock's speed
    at the end (below 1 where the lab slowed it to keep up); browser_priority: see browser_command;
    browser_cores: the pages' CPU over the window; controllers: the arms' controllers in place of 1..arms (an own
    law as a control.external.LawSpec); bare_us: a bare mj_step in the simulation thread over the window (median
    of add_probe's); per_plant_step: the server's CPU per plant-step (each arm and each twin a plant) in those bare
    steps. physics: the page's three physics views on (live/physics.py: a ghost twin per arm, stepped in its arm's
    loop, the inertia ellipsoid and 5's leak in every snapshot, and their drawing), by the commands their
    checkboxes post."""
    import subprocess

    from ..server import serve, shutdown

    port = _free_port()
    with tempfile.TemporaryDirectory() as tmp:
        app, lab, server = serve("127.0.0.1", port, recordings=tmp if record else None, block=False,
                                 controllers=list(controllers or range(1, arms + 1)))
        if twins:
            add_twins(lab)
        if physics:
            from ..live.commands import ShowPhysics
            from ..live.physics import Shown

            for what in Shown.names():
                lab.post(ShowPhysics(what, True))
        probe = add_probe(lab)
        pages = subprocess.Popen(browser_command(browsers, port, browser_priority), stdout=subprocess.PIPE,
                                 text=True, start_new_session=True)
        assert pages.stdout is not None  # stdout=PIPE
        try:
            if pages.stdout.readline().strip() != "ready":
                raise RuntimeError("the browsers did not start")
            group = descendants(pages.pid)
            if browser_priority == "low":
                lower(group)
            time.sleep(warmup)  # connected and rendering
            b0, p0 = cpu_ticks(group), len(probe)
            c0, w0, s0 = time.process_time(), time.monotonic(), lab.snapshot().t
            time.sleep(seconds)
            c1, w1, s1 = time.process_time(), time.monotonic(), lab.snapshot().t
            b1, bare = cpu_ticks(group), sorted(probe[p0:])
            clients = len(server.get_clients())
            status = lab.snapshot().status
            speed, scene_rate = status.speed, status.scene_rate
        finally:
            _stop_pages(pages)
            shutdown(app, lab, server)
    cpu, plants = (c1 - c0) / (w1 - w0), len(lab.arms) * (2 if twins or physics else 1)
    bare_s = bare[len(bare) // 2] if bare else float("nan")
    plant_steps = plants * (s1 - s0) / lab.arms[0].runner.sim.dt / (w1 - w0)  # per second of wall
    return {"browsers": browsers, "clients": clients, "rtf": (s1 - s0) / (w1 - w0), "cpu_cores": cpu,
            "seconds": seconds, "arms": len(lab.arms), "twins": twins, "physics": physics, "speed": speed,
            "browser_priority": browser_priority, "browser_cores": (b1 - b0) / os.sysconf("SC_CLK_TCK") / (w1 - w0),
            "scene_rate": scene_rate, "plants": plants, "bare_us": 1e6 * bare_s,
            "per_plant_step": cpu / (plant_steps * bare_s)}


def _client(port: int, kp: str, stop, address: str = "127.0.0.1") -> None:
    """One websocket client in viser's protocol from source `address` (a loopback alias stands for a machine of
    its own: the lab takes a few connections per address, server/addresses.py): its camera once, then a gain
    change (Kp) every 0.2 s until `stop` is set; what the server sends is read and dropped."""
    import threading

    import msgpack
    import viser
    from websockets.sync.client import connect
    from websockets.typing import Subprotocol

    ws = connect(f"ws://127.0.0.1:{port}", subprotocols=[Subprotocol(f"viser-v{viser.__version__}")], max_size=None,
                 source_address=(address, 0))
    ws.send(msgpack.packb({"type": "ViewerCameraMessage", "wxyz": [1.0, 0, 0, 0], "position": [1.0, 1.9, 0.4],
                           "fov": 1.0, "near": 0.01, "far": 100.0, "image_height": 600, "image_width": 800,
                           "look_at": [0.3, 0.3, 0], "up_direction": [0, 0, 1]}))

    def read() -> None:
        try:
            while True:
                ws.recv()
        except Exception:  # closed
            pass

    threading.Thread(target=read, daemon=True).start()
    k = 0
    while not stop.wait(0.2):
        k += 1
        ws.send(msgpack.packb({"type": "GuiUpdateMessage", "uuid": kp, "updates": {"value": 45.0 + k % 10}}))
    ws.close()


def load(clients: int = 25, seconds: float = 15.0, record: bool = True) -> dict:
    """The lab's real-time factor, CPU and memory with `clients` websocket clients connected (viser's protocol,
    each sending its camera and a gain change every 0.2 s, the way a class's browsers talk), over `seconds`."""
    import threading

    from ..server import serve, shutdown
    from ..server._viser_compat import handle_uuid

    port = _free_port()
    stop = threading.Event()
    with tempfile.TemporaryDirectory() as tmp:
        app, lab, server = serve("127.0.0.1", port, recordings=tmp if record else None, block=False)
        kp = handle_uuid(app.gains["Kp"])
        rss0 = rss_mb()
        threads = [threading.Thread(target=_client, args=(port, kp, stop, f"127.0.2.{i % 250 + 1}"), daemon=True)
                   for i in range(clients)]  # each client a machine of its own
        for t in threads:
            t.start()
        deadline = time.monotonic() + 60.0
        while len(server.get_clients()) < clients and time.monotonic() < deadline:
            time.sleep(0.05)
        connected = len(server.get_clients())
        c0, w0, s0 = time.process_time(), time.monotonic(), lab.snapshot().t
        time.sleep(seconds)
        c1, w1, s1 = time.process_time(), time.monotonic(), lab.snapshot().t
        rss1 = rss_mb()
        stop.set()
        for t in threads:
            t.join(timeout=5)
        shutdown(app, lab, server)
    return {"clients": connected, "rtf": (s1 - s0) / (w1 - w0), "cpu_cores": (c1 - c0) / (w1 - w0),
            "rss_start_MB": rss0, "rss_end_MB": rss1, "seconds": seconds}
