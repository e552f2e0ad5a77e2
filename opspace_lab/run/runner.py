"""One closed-loop step, for batch runs and the live lab alike: the one place that advances a run's state.

    measure (Sensing) -> target (task clock) -> controller (every control tick) -> delay line -> torque limits
    -> actuator lag -> push or drag spring -> mj_step (Simulation)
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..control.gains import Gains
from ..control.external import LawError
from ..control.law_state import build_controller
from ..control.target import Target
from ..control.tasks import Task
from ..model.dynamics import controller_model, resolve_params
from ..model.params import load_params
from ..model.robot import Robot
from ..model.spatial import quat_from_rotation
from ..plant.actuation import Actuator, DelayLine
from ..plant.family import plant_params
from ..plant.presets import Preset, Push, PushReplay
from ..plant.sensing import Sensing
from ..plant.simulation import Simulation

# Divergence: the run is stopped and reported, never left spinning in NaN.
MAX_JOINT_SPEED = 50.0  # [rad/s] far beyond the arm's hydraulics
MAX_TASK_ERROR = 0.5  # [m] beyond any tracking error of a working controller
BLEND = 0.2  # [s] cross-fade of a controller switch


# The run's log, one row per physics step: (name, width), "n" = joints. The recorder reads the same names.
LOG_FIELDS = (("q", "n"), ("qd", "n"), ("tau_cmd", "n"), ("tau", "n"), ("p", 3), ("p_target", 3), ("quat", 4),
              ("quat_target", 4), ("elbow", 3), ("force", 3), ("point", 3), ("link", 1), ("local", 3))
# force, point, link, local: the perturbation the step applies (Simulation.perturbation), link -1 for none


class StepLog(dict):
    """The per-step log: name -> (rows, width) array, as LOG_FIELDS. The arrays are column views of one buffer
    `rows` (rows, total width), so that a step writes its row in one call (_log_row)."""

    def __init__(self, rows: int, n: int, fill: float = np.nan):
        widths = {name: n if w == "n" else w for name, w in LOG_FIELDS}
        self.rows = np.full((rows, sum(widths.values())), fill)
        if self.rows.shape[1] != 4 * n + 27:
            raise AssertionError("_log_row writes the columns of LOG_FIELDS: keep the two in step")
        start = 0
        for name, _ in LOG_FIELDS:
            super().__setitem__(name, self.rows[:, start:start + widths[name]])
            start += widths[name]


def decimation(control_rate: float, dt: float) -> int:
    """Physics steps per control step."""
    rate = float(control_rate)
    if not np.isfinite(rate) or rate <= 0:
        raise ValueError(f"control_rate must be a positive number [Hz], got {control_rate!r}")
    ratio = 1.0 / (dt * rate)
    k = int(round(ratio))
    if k < 1 or abs(ratio - k) > 1e-6:
        raise ValueError(f"control_rate {rate:g} Hz must divide the physics rate {1 / dt:g} Hz (e.g. 1080, 540, 360)")
    return k


@njit(cache=True, nogil=True)
def _divergence(q, qd, tau, p_target, p) -> int:
    """0: fine; 1: a non-finite state or torque; 2: a joint speed beyond MAX_JOINT_SPEED; 3: a hand error beyond
    MAX_TASK_ERROR."""
    s = 0.0
    for i in range(q.shape[0]):
        s += q[i] + qd[i] + tau[i]
    if not np.isfinite(s):  # NaN or inf anywhere
        return 1
    for i in range(qd.shape[0]):
        if abs(qd[i]) > MAX_JOINT_SPEED:
            return 2
    e2 = 0.0
    for i in range(3):
        e2 += (p_target[i] - p[i]) ** 2
    return 3 if np.sqrt(e2) > MAX_TASK_ERROR else 0


def _divergence_message(code: int, t: float, qd, p_target, p) -> str:
    if code == 1:
        return f"non-finite state or torque at t = {t:.3f} s"
    if code == 2:
        return f"joint speed {np.abs(qd).max():.1f} rad/s > {MAX_JOINT_SPEED} at t = {t:.3f} s"
    return f"hand error {np.linalg.norm(p_target - p):.3f} m > {MAX_TASK_ERROR} m at t = {t:.3f} s"


@njit(cache=True, nogil=True)
def _log_row(rows, row, q, qd, tau, applied, hand_xpos, hand_xmat, x_d, orientation, quat0, elbow,
             perturbation) -> int:
    """The step's row of LOG_FIELDS (q, qd, tau_cmd, tau, p, p_target, quat, quat_target, elbow, force, point,
    link, local) into rows[row]; returns the divergence code (_divergence) of the state and the command."""
    n = q.shape[0]
    r = rows[row]
    r[0:n], r[n:2 * n], r[2 * n:3 * n], r[3 * n:4 * n] = q, qd, tau, applied
    c = 4 * n
    r[c:c + 3], r[c + 3:c + 6] = hand_xpos, x_d[0:3]
    r[c + 6:c + 10] = quat_from_rotation(hand_xmat.reshape(3, 3))
    r[c + 10:c + 14] = x_d[9:13] if orientation else quat0
    r[c + 14:c + 17] = elbow
    r[c + 17:c + 27] = perturbation
    return _divergence(q, qd, tau, x_d[0:3], hand_xpos)


def param_set(robot: Robot, name: str | None) -> dict | None:
    return load_params(resolve_params(robot, name), robot.joint_names) if name else None


class Runner:
    """A run's state: plant, sensing, delay line, actuator, controller and task clock. controller: a built-in's
    number 1-8, or a LawSpec (control.external: a law from a file), run through the same step."""

    far_is_divergence = True  # a hand beyond MAX_TASK_ERROR of its target ends the run; the live lab's arms set
    #                           False: an arm pulled that far by a drag is far, not unstable (server/arm.py)

    def __init__(self, robot: Robot, preset: Preset, controller, gains: Gains, task: Task,
                 params: str | None = None, seed: int = 0, push: Push | None = None,
                 replay: PushReplay | None = None):
        self.robot, self.preset, self.seed, self.push, self.replay = robot, preset, seed, push, replay
        self.sim = Simulation(robot, plant_params(robot, preset, seed), preset.payload,
                              param_set(robot, preset.plant_friction),
                              preset.plant_bias(robot.n), preset.coulomb_scale)
        self.decim = decimation(preset.control_rate, self.sim.dt)
        self.model = controller_model(robot, params or preset.model_params, preset.model_error, seed,
                                      preset.mass_matrix_error, preset.gravity_error)
        self.controller, self.gains = controller, gains
        self.ctrl = build_controller(controller, self.model, gains, preset.derivative_cutoff,
                                     preset.anchored_reference, self._clock)
        self.task = task
        self.dt_control = self.sim.dt * self.decim
        self.x_d = np.zeros(19)  # the packed target of the present step (Task.vector_into)
        self.reset()

    def reset(self) -> None:
        """Back to the default posture at rest, sim time 0, fresh sensing, actuator and delay line."""
        sim, n = self.sim, self.robot.n
        sim.reset(self.robot.q_default)
        self.sensing = Sensing(self.preset, n, sim.dt, np.random.default_rng(self.seed))
        self.sensing.reset(sim.q(), sim.qd())
        self.actuator = Actuator(self.preset.actuator_tau, n, sim.dt, sim.tau_max)
        self.center, self.quat0 = sim.hand_position(), sim.hand_quat()
        self.delay = DelayLine(self.preset.delay)  # commands computed but not yet applied
        self.tau = np.zeros(n)
        self.k = 0
        self.task_start = 0.0
        self.saturated_now = False
        self._pushing = False
        self._old = None  # the previous controller while a switch cross-fades
        self._last_meas = (sim.q(), sim.qd())
        self.ctrl.reset(sim.q(), sim.qd())

    def start_at(self, q: np.ndarray, qd: np.ndarray, t: float, task_start: float = 0.0) -> None:
        """Start from a recorded state (a fork): joint positions and velocities at sim time t, the task begun at
        task_start (its phase is t - task_start); sensing, actuator and controller start afresh from it."""
        self.reset()
        sim = self.sim
        sim.reset(np.asarray(q, float), np.asarray(qd, float))
        self.k = int(round(t / sim.dt))
        self.task_start = float(task_start)
        self.sensing.reset(sim.q(), sim.qd())
        self._last_meas = (sim.q(), sim.qd())
        self.ctrl.reset(sim.q(), sim.qd())

    @property
    def t(self) -> float:
        return self.k * self.sim.dt

    def _clock(self) -> float:
        """Sim time [s] of the present step: an external law's s.t (control.law_state)."""
        return self.k * self.sim.dt

    def set_controller(self, number, gains: Gains) -> None:
        """Switch controller (a number, or a LawSpec: control.external) or gains bumplessly: the new one starts
        from the current measured state, and for BLEND seconds the command cross-fades linearly from the old law
        to the new (the laws differ, e.g. in the null-space gravity of controller 6, so a plain switch would step
        the torque)."""
        ctrl = build_controller(number, self.model, gains, self.preset.derivative_cutoff,
                                self.preset.anchored_reference, self._clock)
        ctrl.reset(*self._last_meas)
        self._old = self.ctrl
        self._blend = 0
        self._blend_n = max(1, int(round(BLEND / (self.sim.dt * self.decim))))
        self.ctrl, self.controller, self.gains = ctrl, number, gains

    def set_task(self, task: Task) -> None:
        """Start `task` now, centred where the current task is centred."""
        self.task, self.task_start = task, self.t

    def _phase(self, t: float) -> float:
        """Task time at sim time t."""
        tt = t - self.task_start
        return tt % self.task.duration if self.task.loop else tt

    def target(self, t: float) -> Target:
        return self.task.target(self._phase(t), self.center, self.quat0)

    def step(self, log: StepLog, row: int) -> tuple[bool, str]:
        """One physics step; writes the row's values (LOG_FIELDS) into `log`; returns divergence."""
        sim, k, task = self.sim, self.k, self.task
        t = k * sim.dt
        q, qd = sim.q_now, sim.qd_now  # this instant's state (live views)
        q_meas, qd_meas = self._last_meas = self.sensing.measure(q, qd)
        x_d = self.x_d
        task.vector_into(x_d, self._phase(t), self.center, self.quat0)
        if self.push is not None:
            active = self.push.active(t)
            if active and not self._pushing:
                sim.set_push(self.push.body, self.push.point, self.push.force)
            elif self._pushing and not active:
                sim.clear_push()
            self._pushing = active
        if self.replay is not None:
            self.replay.apply(sim, t)
        bad, message = False, ""
        tick = k % self.decim == 0
        if tick:
            try:
                tau_new = self.ctrl.command(q_meas, qd_meas, x_d, task.m, self.dt_control)
                if self._old is not None:  # cross-fade after a switch
                    self._blend += 1
                    w = self._blend / self._blend_n
                    tau_new = w * tau_new + (1.0 - w) * self._old.command(q_meas, qd_meas, x_d, task.m,
                                                                          self.dt_control)
                    if self._blend >= self._blend_n:
                        self._old = None
            except (np.linalg.LinAlgError, FloatingPointError, LawError) as err:  # LawError: an external law's
                bad, message, tau_new = True, f"controller failed at t = {t:.3f} s: {err}", self.tau
            if k == 0:  # the arm was being held: the actuator starts at this command
                self.actuator.reset(tau_new)
            self.tau = self.delay(tau_new)
        tau = self.tau
        actuator = self.actuator
        applied = actuator(tau)  # clipped to the DAC's range, then lagged: what the step applies
        code = _log_row(log.rows, row, q, qd, tau, applied, sim.hand_xpos, sim.hand_xmat, x_d, task.orientation,
                        self.quat0, sim.elbow_xpos, sim.perturbation())
        if bad:
            return True, message
        if code and (code != 3 or self.far_is_divergence):
            return True, _divergence_message(code, t, qd, x_d[0:3], sim.hand_xpos)
        sim.step(applied)
        self.saturated_now = actuator.saturated and tick  # the command was clipped
        self.k = k + 1
        return False, ""
