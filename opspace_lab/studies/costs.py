"""What a closed-loop step costs, as ratios measured in one run (never wall-clock limits in tests): each
controller's step against a bare mj_step, recording's share of a step, and a profile. `opspace-lab bench --perf`
and `python -m opspace_lab.perf` report them."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from ..record import writer as recording
from ..run.experiment import run_experiment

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


def _floor(r, log, steps: int) -> float:
    """[s] per step of the calls every step of runner `r` (controller 5) makes, in a loop of their own: at a
    control tick the sensors (a preset with a sensing model), the pinocchio pass and the compiled rest
    (kernel.finish_stage), between ticks the compiled rest alone; then mj_step2 + mj_step1: what a step driven
    from Python can reach (Runner.step adds its checks and bookkeeping)."""
    import mujoco

    from ..run import kernel

    r.reset()
    r.step(log, 0)  # bound
    ptr, par, iv, decim, sensed = r._ptr, r.par, r.counters, r.decim, not r.sensing.ideal
    law_pass = r._law_pass or (lambda: r._pass(0))
    mode = kernel.LAW | (kernel.SENSED if sensed else 0)
    m, d, step2, step1 = r.sim.model, r.sim.data, mujoco.mj_step2, mujoco.mj_step1
    t0 = time.perf_counter()
    for k in range(1, steps):  # fewer than a noise block (kernel.NOISE_BLOCK): no refill
        if k % decim:
            kernel.finish_stage(ptr, par, iv, k, k, kernel.NO_LAW)
        else:
            if sensed:
                kernel.sense_stage(ptr, par, iv)
            law_pass()
            kernel.finish_stage(ptr, par, iv, k, k, mode)
        step2(m, d)
        step1(m, d)
    return (time.perf_counter() - t0) / (steps - 1)


def step_costs(preset: str = "ideal", steps: int = 1000, repeats: int = 15, task: str = "figure8_slow",
               laws=()) -> list[dict]:
    """Median wall time of one closed-loop step per controller (Runner.step: sensing, target, controller model,
    law, delay, torque limits, actuator, mj_step and the step's log row), beside a bare mj_step on the same plant
    model; laws: own laws (control.external.LawSpec) timed beside them. Measured interleaved in one process: each
    repeat times the bare step and then every controller, so that a change in the machine's load falls on all of
    them alike. ratio = closed-loop / bare."""
    import mujoco

    from ..control.catalog import CONTROLLERS
    from ..control.external import gains_for, short_name, tag_of
    from ..control.tasks import get_task
    from ..model.robot import load_robot
    from ..plant.presets import get_preset
    from ..run.runner import Runner, StepLog

    robot = load_robot()
    pre = get_preset(preset)
    spec = get_task(task)
    runners = {tag_of(c): Runner(robot, pre, c, gains_for(c, spec.setting, robot), spec)
               for c in (*CONTROLLERS, *laws)}
    log = StepLog(steps, robot.n)
    sim = runners[1].sim  # the bare step runs on a plant of the same preset

    def bare() -> float:
        sim.reset(robot.q_default)
        m, d = sim.model, sim.data
        t0 = time.perf_counter()
        for _ in range(steps):
            mujoco.mj_step(m, d)
        return (time.perf_counter() - t0) / steps

    def closed_loop(runner) -> float:
        runner.reset()
        step = runner.step
        t0 = time.perf_counter()
        for k in range(steps):
            step(log, k)
        return (time.perf_counter() - t0) / steps

    for r in runners.values():  # compile and warm up
        closed_loop(r)
    floor = lambda: _floor(runners[5], log, steps)  # noqa: E731
    floor()
    columns: tuple[int | str, ...] = (0, "floor", *runners)  # the bare step, the floor, each controller
    times: dict[int | str, list[float]] = {c: [] for c in columns}  # [s] per step, one per repeat
    for _ in range(repeats):
        times[0].append(bare())
        times["floor"].append(floor())
        for c, r in runners.items():
            times[c].append(closed_loop(r))
    base = float(np.median(times[0]))
    rows = [{"controller": 0, "name": "bare mj_step", "step_us": base * 1e6, "ratio": 1.0}]
    cost = float(np.median(times["floor"]))
    rows.append({"controller": 0, "name": "floor: controller 5's pass, compiled rest and mj_step2 + mj_step1 alone",
                 "step_us": cost * 1e6, "ratio": cost / base})
    for c in runners:
        cost = float(np.median(times[c]))
        rows.append({"controller": c, "name": short_name(c), "step_us": cost * 1e6, "ratio": cost / base})
    return rows


TRIVIAL_LAW = "class Trivial:\n    def command(self, s):\n        return s.h\n"  # the boundary alone: tau = C + g


def guest_costs(laws=(), steps: int = 3000) -> list[dict]:
    """The guest boundary per control step (control.guest): for a trivial law (tau = h, so the round trip is the
    boundary: the state written into the shared block, two pipe wake-ups, the guest's copy of `s`, the torque
    back) and for each of `laws`, at the lab's start state: the round trip [us] (median, 99th percentile) and the
    guest's own CPU time in it (the law and its copy of s), measured by the guest's thread clock."""
    import tempfile
    from pathlib import Path

    from ..control.external import gains_for, parse_law
    from ..control.law_state import ExternalController
    from ..model.dynamics import controller_model
    from ..model.robot import load_robot

    robot = load_robot()
    model = controller_model(robot)
    q, qd = robot.q_default, np.zeros(robot.n)
    x_d = np.concatenate([model.terms(q, qd).p, np.zeros(6), [1.0, 0.0, 0.0, 0.0], np.zeros(6)])
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        trivial = Path(tmp) / "trivial.py"
        trivial.write_text(TRIVIAL_LAW)
        for spec in (parse_law(f"{trivial}:Trivial"), *laws):
            ctrl = ExternalController(spec, model, gains_for(spec, "high", robot))
            trips, inside = np.empty(steps), np.empty(steps)
            for k in range(steps):
                ctrl.command(q, qd, x_d, 3, 1.0 / 1080.0)
                trips[k], inside[k] = ctrl.guest.elapsed, ctrl.guest.cpu
            ctrl.close()
            rows.append({"law": spec.class_name, "round_trip_us": 1e6 * float(np.median(trips)),
                         "p99_us": 1e6 * float(np.percentile(trips, 99)), "guest_us": 1e6 * float(np.median(inside))})
    return rows


def step_stages(controller=5, preset: str = "ideal", task: str = "figure8_slow", number: int = 20000,
                repeats: int = 5) -> list[tuple[str, float]]:
    """Where one control step's time goes: each stage of Runner.step timed alone [us] (best of `repeats` hot loops
    of `number` calls, on a runner 1000 steps into `task`; each stage carries its own Python call), their sum, and
    the whole step at a control tick, beside a bare mj_step."""
    import timeit

    import mujoco

    from ..control.gains import paper_gains
    from ..control.tasks import get_task
    from ..model.robot import load_robot
    from ..plant.presets import get_preset
    from ..run import kernel
    from ..run.runner import Runner, StepLog

    robot, spec = load_robot(), get_task(task)
    r = Runner(robot, get_preset(preset), controller, paper_gains(controller, spec.setting, robot), spec)
    log = StepLog(1001, robot.n)
    for k in range(1000):
        r.step(log, k)
    sim, ptr, par, iv = r.sim, r._ptr, r.par, r.counters
    mode = kernel.LAW | kernel.SENSED  # the law on the pass, the sensors already read

    def whole():
        r.k = 1000
        r.step(log, 1000)

    def law_on_pass():
        iv[kernel.DELAY_STARTED] = 1
        kernel.finish_stage(ptr, par, iv, 1000, 1000, mode)

    def sense():
        if iv[kernel.NOISE_ROW] == kernel.NOISE_BLOCK - 1:
            iv[kernel.NOISE_ROW] = 0
        kernel.sense_stage(ptr, par, iv)

    def no_law():
        kernel.finish_stage(ptr, par, iv, 1000, 1000, kernel.NO_LAW | kernel.SENSED)

    calls = {
        "sensing (kernel.sense_stage)": sense,
        "pinocchio pass (Runner._pass: ControllerModel.update)": lambda: r._pass(1000),
        "the rest, compiled (kernel.finish_stage: target, law, delay, actuator, log row, divergence, torque)":
            law_on_pass,
        "  of which the law (finish_stage with the law - without)": no_law,
        "mj_step2 + mj_step1 (Simulation.advance)": sim.advance,
        "Runner.step, whole (a control tick)": whole,
        "bare mj_step": lambda: mujoco.mj_step(sim.model, sim.data),
    }
    us = {}
    for name, f in calls.items():
        us[name] = min(timeit.repeat(f, number=number, repeat=repeats)) / number * 1e6
    names = list(calls)
    us[names[3]] = us[names[2]] - us[names[3]]
    parts = names[:3] + [names[4]]
    rows = [(name, us[name]) for name in names[:5]]
    return rows + [("sum of the stages", sum(us[name] for name in parts))] + [(name, us[name]) for name in names[5:]]


def run_costs(task: str = "figure8_slow", controller=5, preset: str = "ideal", repeats: int = 5,
              short_runs: int = 20, short: float = 1.0) -> dict:
    """What a whole run costs beyond its steps, from interleaved repeats in one process (the first run of the
    process comes before them: it loads the set-up, step.first_use): each repeat times one whole run_experiment
    of `task` (set-up, steps, result), the same number of Runner.step calls on a runner built beforehand, and as
    many bare mj_steps; then `short_runs` runs of `short` seconds each. Medians; whole / steps is the set-up's
    bill, setup_ms the whole run's time beyond its steps."""
    import mujoco

    from ..control.external import gains_for
    from ..control.tasks import get_task
    from ..model.robot import load_robot
    from ..plant.presets import get_preset
    from ..run.runner import Runner, StepLog
    from ..run.step import describe_first_use

    t0 = time.perf_counter()
    run_experiment(task, controller=controller, preset=preset, duration=0.01)  # the process's first run
    first = (time.perf_counter() - t0, describe_first_use())
    robot, spec = load_robot(), get_task(task)
    n_steps = len(run_experiment(task, controller=controller, preset=preset).t)
    runner = Runner(robot, get_preset(preset), controller, gains_for(controller, spec.setting, robot), spec)
    log = StepLog(n_steps, robot.n)
    sim = runner.sim
    whole, steps, bare, short_whole = [], [], [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        run_experiment(task, controller=controller, preset=preset)
        t1 = time.perf_counter()
        runner.reset()
        for k in range(n_steps):
            runner.step(log, k)
        t2 = time.perf_counter()
        for _ in range(n_steps):
            mujoco.mj_step(sim.model, sim.data)
        t3 = time.perf_counter()
        whole.append(t1 - t0)
        steps.append(t2 - t1)
        bare.append(t3 - t2)
    n_short = int(round(short / sim.dt)) + 1
    for _ in range(short_runs):
        t0 = time.perf_counter()
        run_experiment(task, controller=controller, preset=preset, duration=short)
        short_whole.append(time.perf_counter() - t0)
    w, s, b = (float(np.median(x)) for x in (whole, steps, bare))
    step_s = s / n_steps
    return {"task": task, "controller": controller, "preset": preset, "steps": n_steps, "whole_s": w, "steps_s": s,
            "bare_s": b, "whole_over_steps": w / s, "steps_over_bare": s / b, "setup_ms": (w - s) * 1e3,
            "short": short, "short_steps": n_short, "short_whole_ms": float(np.median(short_whole)) * 1e3,
            "short_over_steps": float(np.median(short_whole)) / (n_short * step_s), "first_run_s": first[0],
            "first_use": first[1], "repeats": repeats, "short_runs": short_runs}
