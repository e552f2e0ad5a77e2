"""Benchmarks, reported as ratios from one run (the tests assert none of them):

    python -m opspace_lab.perf        the cost of recording, as a fraction of a closed-loop step
    python -m opspace_lab.perf live   the browser lab's real-time factor and CPU with 1 and 3 browsers
    python -m opspace_lab.perf load   the same with 25 websocket clients changing a gain 5 times a second each
    python -m opspace_lab.perf soak   a 10-minute live session with recording on: RSS, threads, disk per minute
    python -m opspace_lab.perf recordings   200 recorded runs in one process: threads and RSS
    python -m opspace_lab.perf readers      inspect and compare on an hour of live session: peak RSS and time

(`opspace-lab bench --perf` gives each controller's closed-loop step against a bare mj_step.) This module sits at
the command line's level: it drives the server as well as the studies.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

from .studies.costs import recording_overhead

BROWSERS = """
import asyncio, sys
from playwright.async_api import async_playwright

async def main(port, n):
    async with async_playwright() as p:
        b = await p.chromium.launch(executable_path="/usr/bin/chromium", args=[
            "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
            "--disable-sync", "--no-first-run", "--enable-unsafe-swiftshader"])
        pages = [await b.new_page(viewport={"width": 1200, "height": 800}) for _ in range(n)]
        for pg in pages:
            await pg.goto(f"http://127.0.0.1:{port}")
        print("ready", flush=True)
        await asyncio.sleep(3600)

asyncio.run(main(int(sys.argv[1]), int(sys.argv[2])))
"""


def _browser_command(browsers: int, port: int, priority: str) -> list[str]:
    """The command that runs the headless pages. priority "low": at nice 19 and, where setpriv is there, without
    the right to raise it again (Chromium, run as root, lifts its GPU and compositor threads to nice -8 above the
    lab): the pages take what the lab leaves, as a class's browsers do on their own machines. "chromium": as
    Chromium sets itself, the worst case of one machine serving and rendering."""
    import shutil
    import sys

    cmd = [sys.executable, "-c", BROWSERS, str(port), str(browsers)]
    if priority == "chromium":
        return cmd
    cmd = ["nice", "-n", "19", *cmd]
    if shutil.which("setpriv"):
        cmd = ["setpriv", "--bounding-set", "-sys_nice", "--inh-caps", "-sys_nice", *cmd]
    return cmd


def _cpu_ticks(pids) -> int:
    """user + system clock ticks of these processes (those gone count nothing)."""
    total = 0
    for pid in pids:
        try:
            with open(f"/proc/{pid}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
            total += int(fields[11]) + int(fields[12])
        except (OSError, IndexError, ValueError):
            pass
    return total


def _descendants(root: int) -> list[int]:
    """root and every process below it (Chromium's zygote starts sessions of its own: not one process group)."""
    parent = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as f:
                    parent[int(entry)] = int(f.read().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                pass
    found, frontier = [root], [root]
    while frontier:
        frontier = [pid for pid, ppid in parent.items() if ppid in frontier]
        found.extend(frontier)
    return found


def _lower(pids) -> None:
    """Nice 19 for these processes' scheduler autogroups too: with autogroups on (Linux's default for desktop
    sessions), nice counts only inside a session, and Chromium starts a session of its own, which would otherwise
    share the cores half and half with the lab's."""
    for pid in pids:
        try:
            with open(f"/proc/{pid}/autogroup", "w") as f:
                f.write("19")
        except OSError:
            pass


def live_rtf(browsers: int = 1, seconds: float = 15.0, record: bool = True, arms: int = 1,
             browser_priority: str = "low", warmup: float = 10.0) -> dict:
    """The browser lab's real-time factor and the server process's CPU use with `browsers` headless Chromium
    pages connected (Debian's /usr/bin/chromium through playwright, driven from a process of their own, as a
    class's browsers would be) and recording on; arms > 1: side by side, one arm per controller 1..arms. rtf: sim
    time over wall time, over `seconds` after `warmup` seconds with the pages connected; speed: the clock's speed
    at the end (below 1 where the lab slowed it to keep up); browser_priority: see _browser_command;
    browser_cores: the pages' CPU over the window."""
    import signal
    import socket
    import subprocess

    from .server import serve, shutdown

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with tempfile.TemporaryDirectory() as tmp:
        app, lab, server = serve("127.0.0.1", port, recordings=tmp if record else None, block=False,
                                 controllers=list(range(1, arms + 1)) if arms > 1 else None)
        first = lab.arms[0] if arms > 1 else lab
        pages = subprocess.Popen(_browser_command(browsers, port, browser_priority), stdout=subprocess.PIPE,
                                 text=True, start_new_session=True)
        try:
            if pages.stdout.readline().strip() != "ready":
                raise RuntimeError("the browsers did not start")
            group = _descendants(pages.pid)
            if browser_priority == "low":
                _lower(group)
            time.sleep(warmup)  # connected and rendering
            b0 = _cpu_ticks(group)
            c0, w0, s0 = time.process_time(), time.monotonic(), first.snapshot().t
            time.sleep(seconds)
            c1, w1, s1 = time.process_time(), time.monotonic(), first.snapshot().t
            b1 = _cpu_ticks(group)
            clients = len(server.get_clients())
            speed, scene_rate = first.settings.speed, app.scene_rate
        finally:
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
            shutdown(app, lab, server)
    return {"browsers": browsers, "clients": clients, "rtf": (s1 - s0) / (w1 - w0), "cpu_cores": (c1 - c0) / (w1 - w0),
            "seconds": seconds, "arms": arms, "speed": speed, "browser_priority": browser_priority,
            "browser_cores": (b1 - b0) / os.sysconf("SC_CLK_TCK") / (w1 - w0), "scene_rate": scene_rate}


def _rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def load(clients: int = 25, seconds: float = 15.0, record: bool = True) -> dict:
    """The lab's real-time factor, CPU and memory with `clients` websocket clients connected (viser's protocol,
    each sending its camera and a gain change every 0.2 s, the way a class's browsers talk), over `seconds`."""
    import socket
    import threading

    import msgpack
    import viser
    from websockets.sync.client import connect

    from .server import serve, shutdown

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    stop = threading.Event()
    with tempfile.TemporaryDirectory() as tmp:
        app, lab, server = serve("127.0.0.1", port, recordings=tmp if record else None, block=False)
        kp = app.gains["Kp"]._impl.uuid

        def client(i: int) -> None:
            ws = connect(f"ws://127.0.0.1:{port}", subprotocols=[f"viser-v{viser.__version__}"], max_size=None)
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

        rss0 = _rss_mb()
        threads = [threading.Thread(target=client, args=(i,), daemon=True) for i in range(clients)]
        for t in threads:
            t.start()
        deadline = time.monotonic() + 60.0
        while len(server.get_clients()) < clients and time.monotonic() < deadline:
            time.sleep(0.05)
        connected = len(server.get_clients())
        c0, w0, s0 = time.process_time(), time.monotonic(), lab.snapshot().t
        time.sleep(seconds)
        c1, w1, s1 = time.process_time(), time.monotonic(), lab.snapshot().t
        rss1 = _rss_mb()
        stop.set()
        for t in threads:
            t.join(timeout=5)
        shutdown(app, lab, server)
    return {"clients": connected, "rtf": (s1 - s0) / (w1 - w0), "cpu_cores": (c1 - c0) / (w1 - w0),
            "rss_start_MB": rss0, "rss_end_MB": rss1, "seconds": seconds}


def _threads() -> int:
    import os

    return len(os.listdir("/proc/self/task"))


def soak(minutes: float = 10.0, switch_every: float = 60.0, sample_every: float = 10.0,
         task: str = "figure8_orient_slow") -> dict:
    """A live session with recording on for `minutes`: the lab serving (no browser) on `task` (an orientation
    task records the most), its controller switched every `switch_every` s (a new segment each time). RSS and
    threads sampled every `sample_every` s; the growth is the slope of a least-squares line through the samples
    after the first minute (warm-up)."""
    import socket

    import numpy as np

    from .server import serve, shutdown

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with tempfile.TemporaryDirectory() as tmp:
        app, lab, server = serve("127.0.0.1", port, recordings=tmp, block=False)
        lab.mailbox.post("task", task)
        samples = []  # (minutes, RSS MB, threads, bytes on disk)
        t0 = time.monotonic()
        next_switch, k = switch_every, 0
        try:
            while (now := time.monotonic() - t0) < 60.0 * minutes:
                if now >= next_switch:
                    k += 1
                    lab.mailbox.post("controller", (1, 5, 2, 6)[k % 4])
                    next_switch += switch_every
                disk = sum(f.stat().st_size for f in __import__("pathlib").Path(tmp).rglob("*.rrd"))
                samples.append((now / 60.0, _rss_mb(), _threads(), disk))
                time.sleep(sample_every)
            sim_t = lab.snapshot().t
        finally:
            shutdown(app, lab, server)
        segments = len(lab.segments)
    a = np.array(samples)
    late = a[a[:, 0] >= 1.0] if (a[:, 0] >= 1.0).sum() >= 3 else a
    slope = float(np.polyfit(late[:, 0], late[:, 1], 1)[0])
    disk_rate = float(np.polyfit(a[:, 0], a[:, 3], 1)[0])  # bytes per minute
    return {"minutes": minutes, "task": task, "sim_minutes": sim_t / 60.0, "segments": segments,
            "rss_MB": (a[0, 1], a[-1, 1]),
            "rss_MB_per_min": slope, "threads": (int(a[0, 2]), int(a[:, 2].max()), int(a[-1, 2])),
            "disk_GB_per_hour": disk_rate * 60 / 1e9}


def many_recordings(runs: int = 200) -> dict:
    """`runs` short recorded runs in one process: its threads and RSS after the first, the 20th and the last."""
    import os

    from .run.experiment import run_experiment

    marks = {}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(runs):
            run_experiment("step", controller=5, duration=0.2, record=os.path.join(tmp, f"r{i}.rrd"))
            if i + 1 in (1, 20, runs):
                marks[i + 1] = (_threads(), _rss_mb())
    return {"runs": runs, "marks": marks}


def hour_file(path, minutes: float = 60.0, control_rate: float = 1080.0) -> dict:
    """Write the recording one `minutes`-long live segment makes (an orientation task, the lab's series, rates
    and sends: SEND_PERIOD of rows at a time on a clock that runs at real time, the 3D scene included) from
    synthetic rows, as fast as the recorder takes them: what the reader benchmarks read. Returns its size."""
    import numpy as np

    from .model.geometry import visual_geoms
    from .model.robot import load_robot
    from .plant.simulation import Simulation
    from .record.writer import POSE_RATE, SEND_PERIOD, RunRecorder
    from .run.runner import LOG_FIELDS

    robot = load_robot()
    sim = Simulation(robot)
    sim.reset(robot.q_default)
    n = robot.n
    settings = {"task": "figure8_orient_slow", "controller": 5, "controller_name": "simplified_accel",
                "preset": "ideal", "seed": 0, "params": "exact", "window": [0.0, 1e9], "control_rate": control_rate,
                "physics_rate": 1080.0, "live": True, "segment": "synthetic/001", "t_origin": 0.0, "gains": {}}
    now = [0.0]
    rec = RunRecorder(path, settings, joint_names=robot.joint_names, q_rest=robot.q_rest, tau_max=robot.torque_limits,
                      bodies=sim.body_names, geoms=visual_geoms(sim.model), orientation=True,
                      control_rate=control_rate, clock=lambda: now[0])
    rng = np.random.default_rng(0)
    block = int(round(SEND_PERIOD * control_rate))  # the rows of one send, as the live lab sends them
    widths = {name: n if w == "n" else w for name, w in LOG_FIELDS}
    xpos, xquat = sim.body_poses()
    t_end = 60.0 * minutes
    for b in range(int(round(t_end * control_rate / block))):
        t = (b * block + np.arange(block)) / control_rate
        rows = {name: rng.normal(0.0, 0.01, (block, w)) for name, w in widths.items()}
        rows["p_target"] = np.c_[0.4 + 0.1 * np.sin(t), np.full(block, 0.36), 0.1 * np.sin(2 * t)]
        rows["p"] = rows["p_target"] + rng.normal(0, 1e-3, (block, 3))
        rows["quat"] = rows["quat_target"] = np.tile([1.0, 0, 0, 0], (block, 1))
        rows["quat"][:, 1] = 1e-3 * np.sin(t)
        rows["link"] = np.full((block, 1), -1.0)
        for tp in np.arange(t[0], t[-1], 1.0 / POSE_RATE):
            rec.log_pose(float(tp), xpos, xquat, rows["p"][0], rows["elbow"][0])
        now[0] = float(t[-1])  # the recorder's clock: sim time, at real time
        rec.send(t, 1.7e9 + t, rows)
    rec.close()
    return {"path": str(path), "bytes": Path(path).stat().st_size, "minutes": minutes}


def _child_peak(cmd: list[str]) -> tuple[float, float, int]:
    """(wall seconds, peak RSS MB, exit code) of a command run to its end."""
    import os
    import subprocess

    t0 = time.monotonic()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    _, status, usage = os.wait4(proc.pid, 0)
    return time.monotonic() - t0, usage.ru_maxrss / 1024.0, os.waitstatus_to_exitcode(status)


def readers(minutes: float = 60.0) -> dict:
    """`opspace-lab inspect` and `compare` on the file `minutes` of live session write (one segment)."""
    import subprocess
    import sys

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "hour.rrd"
        t0 = time.monotonic()  # written in a child: this process stays small, and a child's peak RSS is its own
        subprocess.run([sys.executable, "-c", f"from opspace_lab.perf import hour_file; hour_file({str(path)!r}, "
                        f"{minutes!r})"], check=True)
        write_s = time.monotonic() - t0
        exe = [sys.executable, "-m", "opspace_lab.cli"]
        out = {"file_GB": path.stat().st_size / 1e9, "minutes": minutes, "write_s": write_s}
        out["inspect"] = _child_peak(exe + ["inspect", str(path)])
        out["compare"] = _child_peak(exe + ["compare", str(path), "-o", str(Path(tmp) / "merged.rrd")])
        out["merged_GB"] = (Path(tmp) / "merged.rrd").stat().st_size / 1e9
    return out


def main(argv: list[str] | None = None) -> int:
    import argparse

    parser = argparse.ArgumentParser(prog="python -m opspace_lab.perf", description=__doc__.split("\n\n")[0])
    parser.add_argument("what", nargs="?", choices=("recording", "live", "load", "soak", "recordings", "readers"),
                        default="recording",
                        help="recording: its cost per step (default); live: the browser lab's real-time factor with "
                             "browsers; load: the same with many websocket clients; soak: a live session's memory, "
                             "threads and disk; recordings: threads over many recorded runs; readers: inspect and "
                             "compare on an hour of session")
    parser.add_argument("--minutes", type=float, default=None,
                        help="soak: the session's length (default 10); readers: the file's (default 60)")
    parser.add_argument("--runs", type=int, default=200, help="recordings: recorded runs")
    parser.add_argument("--clients", type=int, default=25, help="load: websocket clients")
    parser.add_argument("--repeats", type=int, default=5, help="recording: interleaved runs of each kind")
    parser.add_argument("--browsers", type=int, nargs="+", default=[1, 3], help="live: browsers per measurement")
    parser.add_argument("--arms", type=int, default=1, help="live: arms side by side (controllers 1..ARMS), 1-8")
    parser.add_argument("--seconds", type=float, default=15.0, help="live: the measured window [s]")
    parser.add_argument("--browser-priority", choices=("low", "chromium"), default="low",
                        help="live: the pages at nice 19 (low, default: they take what the lab leaves, as browsers on "
                             "a class's own machines) or as Chromium sets itself (its GPU threads at nice -8 when run "
                             "as root: one machine serving and rendering)")
    args = parser.parse_args(argv)
    if min([args.repeats, args.clients, *args.browsers]) < 1 or not args.seconds > 0:
        parser.error("--repeats, --clients and --browsers take integers >= 1, --seconds a time > 0")
    if args.what == "soak":
        r = soak(args.minutes or 10.0)
        print(f"live session on {r['task']}, recording on, {r['minutes']:g} min "
              f"({r['sim_minutes']:.1f} min of sim time, "
              f"{r['segments']} segments): RSS {r['rss_MB'][0]:.0f} -> {r['rss_MB'][1]:.0f} MB, growth "
              f"{r['rss_MB_per_min']:+.2f} MB/min after the first minute; threads {r['threads'][0]} at start, "
              f"{r['threads'][1]} at most, {r['threads'][2]} at the end; disk {r['disk_GB_per_hour']:.2f} GB per hour")
        return 0
    if args.what == "recordings":
        r = many_recordings(args.runs)
        print(f"{r['runs']} recorded runs in one process: " + ", ".join(
            f"after {k}: {th} threads, RSS {mb:.0f} MB" for k, (th, mb) in r["marks"].items()))
        return 0
    if args.what == "readers":
        r = readers(args.minutes or 60.0)
        print(f"{r['minutes']:g} min of live session (orientation task, 1080 Hz): {r['file_GB']:.3f} GB, written "
              f"in {r['write_s']:.0f} s")
        for name in ("inspect", "compare"):
            wall, peak, code = r[name]
            print(f"opspace-lab {name:8s} {wall:6.1f} s, peak RSS {peak:6.0f} MB (exit {code})")
        print(f"merged file {r['merged_GB']:.3f} GB")
        return 0
    if args.what == "load":
        r = load(args.clients, args.seconds)
        print(f"{r['clients']} websocket clients (camera + a gain change every 0.2 s each), recording on: real-time "
              f"factor {r['rtf']:.3f}, server process CPU {100 * r['cpu_cores']:.0f} % of one core, RSS "
              f"{r['rss_start_MB']:.0f} -> {r['rss_end_MB']:.0f} MB over {r['seconds']:.0f} s")
        return 0
    if args.what == "live":
        if not 1 <= args.arms <= 8:
            parser.error(f"--arms takes 1 to 8, got {args.arms}")
        for n in args.browsers:
            r = live_rtf(n, args.seconds, arms=args.arms, browser_priority=args.browser_priority)
            slowed = "" if r["speed"] >= 1.0 else f" (the lab slowed its clock to {r['speed']:.2f}x to keep up)"
            print(f"{r['arms']} arm(s), {r['browsers']} browser(s) ({r['clients']} clients, priority "
                  f"{r['browser_priority']}), recording on: real-time factor {r['rtf']:.3f}{slowed}, server process "
                  f"CPU {100 * r['cpu_cores']:.0f} % of one core, the pages {100 * r['browser_cores']:.0f} %, "
                  f"3D view at {r['scene_rate']:.0f} Hz at the end, over {r['seconds']:.0f} s")
        return 0
    r = recording_overhead(repeats=args.repeats)
    print(f"{r['task']}, controller {r['controller']}, {r['steps']} steps ({r['sim_seconds']:.1f} s of sim time), "
          f"medians of {args.repeats} interleaved runs")
    print(f"closed-loop step                      {r['step_us']:7.1f} us")
    print(f"closed-loop step, recorded            {r['recorded_step_us']:7.1f} us")
    print(f"inside the recorder, per step         {r['recorder_us']:7.1f} us")
    print(f"recording cost: attributed            {100 * r['attributed']:7.1f} % of a step")
    print(f"recording cost: difference of medians {100 * r['difference']:7.1f} % of a step   (file {r['file_MB']:.1f} MB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
