"""The compiled step (run.kernel, issue 29) against the step as it was before: its stages called one at a time
from Python (Sensing.measure, Task.vector_into, Controller.command, DelayLine, Actuator, the log row,
Simulation.step), on a second Runner of the same run. Every log column must agree bitwise, for every controller,
with and without the sensing model, the delay line, the actuator's lag, a push, an orientation task, a star that
wraps its phase, a controller switch's cross-fade and a diagnostic model."""

import numpy as np
import pytest

from opspace_lab.control.catalog import CONTROLLERS
from opspace_lab.control.external import LawError
from opspace_lab.control.gains import paper_gains
from opspace_lab.control.tasks import get_task
from opspace_lab.plant.actuation import DelayLine
from opspace_lab.plant.presets import Push, get_preset
from opspace_lab.run import kernel
from opspace_lab.run.runner import Runner, StepLog, _divergence_message

PUSH = Push(body="R_EB", point=(0.0, 0.0, 0.05), force=(0.0, 20.0, 0.0), start=0.05, duration=0.1)


class StagedStep:
    """Runner.step before issue 29, stage by stage in Python, driving `runner`'s own objects (its plant, sensing,
    controller, actuator) with a DelayLine of its own."""

    def __init__(self, runner: Runner):
        self.r = runner
        self.delay = DelayLine(runner.preset.delay)
        self.tau = np.zeros(runner.robot.n)
        runner.sensing._row = kernel.NOISE_BLOCK  # its Python path draws its own blocks, from the same stream
        runner.sensing.rng = np.random.default_rng(runner.seed)

    def step(self, log, row):
        r = self.r
        sim, k, task = r.sim, r.k, r.task
        t = k * sim.dt
        q, qd = sim.q_now, sim.qd_now
        q_meas, qd_meas = r.sensing.measure(q, qd)
        x_d = r.x_d
        task.vector_into(x_d, r._phase(t), r.center, r.quat0)
        if r.push is not None:
            active = r.push.active(t)
            if active and not r._pushing:
                sim.set_push(r.push.body, r.push.point, r.push.force)
            elif r._pushing and not active:
                sim.clear_push()
            r._pushing = active
        bad, tick = False, k % r.decim == 0
        if tick:
            try:
                tau_new = r.ctrl.command(q_meas, qd_meas, x_d, task.m, r.dt_control)
                if r._old is not None:
                    r._blend += 1
                    w = r._blend / r._blend_n
                    tau_new = w * tau_new + (1.0 - w) * r._old.command(q_meas, qd_meas, x_d, task.m, r.dt_control)
                    if r._blend >= r._blend_n:
                        r._old = None
            except (np.linalg.LinAlgError, FloatingPointError, LawError):
                bad, tau_new = True, self.tau
            if k == 0:
                r.actuator.reset(tau_new)
            self.tau = self.delay(tau_new)
        applied = r.actuator(self.tau)
        code = kernel.log_row(log.rows, row, q, qd, self.tau, applied, sim.hand_xpos, sim.hand_xmat, x_d,
                              task.orientation, r.quat0, sim.elbow_xpos, sim.perturbation())
        if bad or code:
            return True, "" if bad else _divergence_message(code, t, qd, x_d[0:3], sim.hand_xpos)
        sim.step(applied)
        r.k = k + 1
        return False, ""


def _runner(controller, preset, task, knobs, push):
    pre = get_preset(preset).with_knobs(**knobs)
    spec = get_task(task)
    return Runner(_runner.robot, pre, controller, paper_gains(controller, spec.setting, _runner.robot), spec,
                  push=push)


CASES = [("ideal", "figure8_orient_fast", {}, None), ("sarcos", "star_fast_high", {}, PUSH),
         ("sarcos", "figure8_slow", {"sensor_noise": 1e-3, "control_rate": 360, "actuator_lag": 0.004}, None),
         ("ideal", "figure8_slow", {"mass_matrix_error": 0.2}, None)]


@pytest.mark.parametrize("preset,task,knobs,push", CASES, ids=["ideal-orient", "sarcos-push", "noise-360Hz",
                                                                "diagnostic-M"])
@pytest.mark.parametrize("controller", list(CONTROLLERS))
def test_the_compiled_step_is_the_staged_step_bitwise(robot, controller, preset, task, knobs, push):
    """1300 steps (more than a noise block), the star's 8 s phase wrapped by starting at t = 7.9 s: the compiled
    step's log equals the staged step's in every column, bit for bit, and both stop at the same step if either
    diverges."""
    _runner.robot = robot
    a, b = _runner(controller, preset, task, knobs, push), _runner(controller, preset, task, knobs, push)
    if task.startswith("star"):
        for r in (a, b):
            r.start_at(r.sim.q(), r.sim.qd(), 7.9)
    staged = StagedStep(b)
    la, lb = StepLog(1300, robot.n), StepLog(1300, robot.n)
    for k in range(1300):
        da, _ = a.step(la, k)
        db, _ = staged.step(lb, k)
        assert da == db, f"step {k}"
        if da:
            break
    assert np.array_equal(la.rows, lb.rows, equal_nan=True)
    assert not np.isnan(la.rows[:k]).any()


def test_a_switch_cross_fades_as_the_staged_step(robot):
    """A switch from controller 5 to 7 mid-run: the cross-fade (stepped from Python) and the bound law after it
    give the staged step's log bitwise."""
    _runner.robot = robot
    a, b = _runner(5, "sarcos", "figure8_slow", {}, None), _runner(5, "sarcos", "figure8_slow", {}, None)
    staged = StagedStep(b)
    la, lb = StepLog(900, robot.n), StepLog(900, robot.n)
    for k in range(900):
        if k == 100:
            for r in (a, b):
                r.set_controller(7, paper_gains(7, "high", robot))
        assert not a.step(la, k)[0] and not staged.step(lb, k)[0]
    assert np.array_equal(la.rows, lb.rows)
    assert a._old is None and a._mode == kernel.LAW  # after the fade the law is the kernel's again


def test_a_failing_law_stops_the_run_with_its_message(robot):
    """A law whose torque is not finite (a NaN gain vector) stops the step with 'controller failed', logs the
    row with the previous command, and writes no torque into MjData."""
    _runner.robot = robot
    r = _runner(5, "ideal", "figure8_slow", {}, None)
    log = StepLog(10, robot.n)
    assert r.step(log, 0) == (False, "")
    r.ctrl.gain_vector[:] = np.nan
    ctrl_before = r.sim.applied.copy()
    bad, message = r.step(log, 1)
    assert bad and message.startswith("controller failed at t = 0.001 s: non-finite torque")
    assert np.array_equal(r.sim.applied, ctrl_before)
    assert np.array_equal(log["tau_cmd"][1], log["tau_cmd"][0]) and r.k == 1
