"""Benchmarks that report ratios measured in one run (never wall-clock limits in tests).

    opspace-lab bench --perf          each controller's closed-loop step against a bare mj_step
    python -m opspace_lab.perf        the cost of recording, as a fraction of a closed-loop step
    python -m opspace_lab.perf live   the browser lab's real-time factor and CPU with 1 and 3 browsers
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from . import recording
from .experiment import run_experiment

_RECORDER_CALLS = ("__init__", "due", "send", "pose_due", "log_pose", "event", "close")


def recording_overhead(task: str = "figure8_slow", controller=5, repeats: int = 5) -> dict:
    """The cost of recording a run, two ways, from interleaved plain and recorded runs of `task`:

    attributed: wall time spent inside the recorder's methods, per step, over the plain run's step time (the
                recorded runs' own loop time excludes it), medians over `repeats`;
    difference: median recorded step time minus median plain step time, over the plain one (noisier: it also
                sees the other load of the machine).
    """
    spent = [0.0]
    originals = {name: getattr(recording.RunRecorder, name) for name in _RECORDER_CALLS}

    def timed(f):
        def g(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return f(*args, **kwargs)
            finally:
                spent[0] += time.perf_counter() - t0
        return g

    plain, recorded, attributed = [], [], []
    try:
        for name, f in originals.items():
            setattr(recording.RunRecorder, name, timed(f))
        with tempfile.TemporaryDirectory() as tmp:
            for i in range(repeats):
                t0 = time.perf_counter()
                res = run_experiment(task, controller=controller)
                t1 = time.perf_counter()
                spent[0] = 0.0
                run_experiment(task, controller=controller, record=Path(tmp) / f"r{i}.rrd")
                t2 = time.perf_counter()
                n = len(res.t)
                plain.append((t1 - t0) / n)
                recorded.append((t2 - t1) / n)
                attributed.append(spent[0] / n)
                size = (Path(tmp) / f"r{i}.rrd").stat().st_size
    finally:
        for name, f in originals.items():
            setattr(recording.RunRecorder, name, f)
    a, b, c = (float(np.median(x)) for x in (plain, recorded, attributed))
    return {"task": task, "controller": controller, "steps": n, "sim_seconds": float(res.t[-1]),
            "step_us": a * 1e6, "recorded_step_us": b * 1e6, "recorder_us": c * 1e6,
            "attributed": c / a, "difference": (b - a) / a, "file_MB": size / 1e6}


def step_costs(preset: str = "ideal", steps: int = 2000, repeats: int = 5) -> list[dict]:
    """Median wall time of one closed-loop step (sensing + controller + mj_step) per controller, beside a bare
    mj_step on the same model, from one process; ratio = closed-loop / bare."""
    import mujoco

    from .controllers import CONTROLLERS, make_controller
    from .dynamics import controller_model
    from .gains import paper_gains
    from .plant import Sensing, get_preset
    from .robot import load_robot
    from .sim import Simulation
    from .tasks import get_task

    robot = load_robot()
    pre = get_preset(preset)
    task = get_task("figure8_slow")
    sim = Simulation(robot)
    rows = []

    def bare() -> float:
        sim.reset(robot.q_default)
        m, d = sim.model, sim.data
        t0 = time.perf_counter()
        for _ in range(steps):
            mujoco.mj_step(m, d)
        return (time.perf_counter() - t0) / steps

    base = float(np.median([bare() for _ in range(repeats)]))
    rows.append({"controller": 0, "name": "bare mj_step", "step_us": base * 1e6, "ratio": 1.0})
    for c in CONTROLLERS:
        model = controller_model(robot, pre.model_params if pre.model_params == "exact" else "exact")
        ctrl = make_controller(c, model, paper_gains(c, "high", robot), pre.derivative_cutoff)

        def loop() -> float:
            sim.reset(robot.q_default)
            sensing = Sensing(pre, robot.n, sim.dt, np.random.default_rng(0))
            sensing.reset(sim.q(), sim.qd())
            center, quat = sim.hand_position(), sim.hand_quat()
            ctrl.reset(sim.q(), sim.qd())
            t0 = time.perf_counter()
            for k in range(steps):
                q, qd = sensing.measure(sim.q(), sim.qd())
                tau = ctrl.torque(q, qd, task.target(k * sim.dt, center, quat), sim.dt)
                sim.step(tau)
            return (time.perf_counter() - t0) / steps

        cost = float(np.median([loop() for _ in range(repeats)]))
        rows.append({"controller": c, "name": CONTROLLERS[c].name, "step_us": cost * 1e6, "ratio": cost / base})
    return rows


def profile_step(controller=5, steps: int = 3000, top: int = 12) -> str:
    """Where one closed-loop step's time goes (cProfile, by own time)."""
    import cProfile
    import io
    import pstats

    prof = cProfile.Profile()
    prof.enable()
    run_experiment("figure8_slow", controller=controller, duration=steps / 1080.0)
    prof.disable()
    out = io.StringIO()
    pstats.Stats(prof, stream=out).sort_stats("tottime").print_stats(top)
    return out.getvalue()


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


def main() -> None:
    r = recording_overhead()
    print(f"{r['task']}, controller {r['controller']}, {r['steps']} steps ({r['sim_seconds']:.1f} s of sim time), "
          "medians of 5 interleaved runs")
    print(f"closed-loop step                      {r['step_us']:7.1f} us")
    print(f"closed-loop step, recorded            {r['recorded_step_us']:7.1f} us")
    print(f"inside the recorder, per step         {r['recorder_us']:7.1f} us")
    print(f"recording cost: attributed            {100 * r['attributed']:7.1f} % of a step")
    print(f"recording cost: difference of medians {100 * r['difference']:7.1f} % of a step   (file {r['file_MB']:.1f} MB)")


if __name__ == "__main__":
    import sys

    if sys.argv[1:] == ["live"]:
        for n in (1, 3):
            r = live_rtf(n)
            print(f"{r['browsers']} browser(s) ({r['clients']} clients), recording on: real-time factor "
                  f"{r['rtf']:.3f}, server process CPU {100 * r['cpu_cores']:.0f} % of one core over {r['seconds']:.0f} s")
    else:
        main()
