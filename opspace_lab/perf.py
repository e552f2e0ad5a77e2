"""Benchmarks, reported as ratios from one run (the tests assert none of them):

    python -m opspace_lab.perf        the cost of recording, as a fraction of a closed-loop step
    python -m opspace_lab.perf live   the browser lab's real-time factor and CPU with 1 and 3 browsers
    python -m opspace_lab.perf load   the same with 25 websocket clients changing a gain 5 times a second each

(`opspace-lab bench --perf` gives each controller's closed-loop step against a bare mj_step.) This module sits at
the command line's level: it drives the server as well as the studies.
"""

from __future__ import annotations

import tempfile
import time

from .studies.costs import recording_overhead


def live_rtf(browsers: int = 1, seconds: float = 15.0, record: bool = True) -> dict:
    """The browser lab's real-time factor and this process's CPU use with `browsers` headless Chromium pages
    connected (Debian's /usr/bin/chromium through playwright) and recording on."""
    import asyncio
    import socket

    from playwright.async_api import async_playwright

    from .server import serve, shutdown

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with tempfile.TemporaryDirectory() as tmp:
        app, lab, server = serve("127.0.0.1", port, recordings=tmp if record else None, block=False)

        async def session():
            async with async_playwright() as p:
                b = await p.chromium.launch(executable_path="/usr/bin/chromium", args=[
                    "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
                    "--disable-sync", "--no-first-run", "--enable-unsafe-swiftshader"])
                pages = [await b.new_page(viewport={"width": 1200, "height": 800}) for _ in range(browsers)]
                for pg in pages:
                    await pg.goto(f"http://127.0.0.1:{port}")
                await asyncio.sleep(4.0)  # connected and rendering
                c0, w0, s0 = time.process_time(), time.monotonic(), lab.snapshot().t
                await asyncio.sleep(seconds)
                c1, w1, s1 = time.process_time(), time.monotonic(), lab.snapshot().t
                clients = len(server.get_clients())
                await b.close()
                return (s1 - s0) / (w1 - w0), (c1 - c0) / (w1 - w0), clients

        try:
            rtf, cpu, clients = asyncio.run(session())
        finally:
            shutdown(app, lab, server)
    return {"browsers": browsers, "clients": clients, "rtf": rtf, "cpu_cores": cpu, "seconds": seconds}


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


def main(argv: list[str] | None = None) -> int:
    import argparse

    parser = argparse.ArgumentParser(prog="python -m opspace_lab.perf", description=__doc__.split("\n\n")[0])
    parser.add_argument("what", nargs="?", choices=("recording", "live", "load"), default="recording",
                        help="recording: its cost per step (default); live: the browser lab's real-time factor with "
                             "browsers; load: the same with many websocket clients")
    parser.add_argument("--clients", type=int, default=25, help="load: websocket clients")
    parser.add_argument("--repeats", type=int, default=5, help="recording: interleaved runs of each kind")
    parser.add_argument("--browsers", type=int, nargs="+", default=[1, 3], help="live: browsers per measurement")
    parser.add_argument("--seconds", type=float, default=15.0, help="live: the measured window [s]")
    args = parser.parse_args(argv)
    if min([args.repeats, args.clients, *args.browsers]) < 1 or not args.seconds > 0:
        parser.error("--repeats, --clients and --browsers take integers >= 1, --seconds a time > 0")
    if args.what == "load":
        r = load(args.clients, args.seconds)
        print(f"{r['clients']} websocket clients (camera + a gain change every 0.2 s each), recording on: real-time "
              f"factor {r['rtf']:.3f}, server process CPU {100 * r['cpu_cores']:.0f} % of one core, RSS "
              f"{r['rss_start_MB']:.0f} -> {r['rss_end_MB']:.0f} MB over {r['seconds']:.0f} s")
        return 0
    if args.what == "live":
        for n in args.browsers:
            r = live_rtf(n, args.seconds)
            print(f"{r['browsers']} browser(s) ({r['clients']} clients), recording on: real-time factor "
                  f"{r['rtf']:.3f}, server process CPU {100 * r['cpu_cores']:.0f} % of one core over {r['seconds']:.0f} s")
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
