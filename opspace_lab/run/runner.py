"""One closed-loop step, for batch runs and the live lab alike: the one place that advances a run's state.

    measure (Sensing) -> target (task clock) -> controller (every control tick) -> delay line -> torque limits
    -> actuator lag -> push or drag spring -> mj_step (Simulation)
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from typing import Any

import numpy as np

from ..control.external import LawError
from ..control.gains import Gains
from ..control.law import Controller
from ..control.law_state import build_controller
from ..control.target import Target
from ..control.tasks import Task
from ..control.work import work_size
from ..model.dynamics import controller_model, params_file
from ..model.packed import LOG_ROW, P_D, TARGET_SIZE
from ..model.params import load_params
from ..model.robot import Robot
from ..plant.actuation import Actuator
from ..plant.family import plant_params
from ..plant.presets import Preset, Push, PushReplay
from ..plant.sensing import Sensing
from ..plant.simulation import Simulation
from . import kernel
from .kernel import (
    FAILED,
    LAW,
    LAW_FAILED,
    MAX_JOINT_SPEED,
    MAX_TASK_ERROR,
    NO_LAW,
    REFILL,
    SATURATED,
    SENSED,
    finish_stage,  # the step's flags as names of this module: no lookup per step
    sense_stage,
)
from .plant_terms import from_plant
from .step import prepare

BLEND = 0.2  # [s] cross-fade of a controller switch
UNUSUAL = REFILL | LAW_FAILED | 15  # a step's status bits beyond SATURATED: Runner._unusual


# The run's log, one row per physics step: (name, width), "n" = joints, the fields of model.packed.LOG_ROW (q, qd,
# tau_cmd, tau, p, p_target, quat, quat_target, elbow, force, point, link, local), that kernel.log_row writes. The
# recorder reads the same names. force, point, link, local: the perturbation the step applies
# (Simulation.perturbation), link -1 for none.
LOG_FIELDS = LOG_ROW.fields

# Controller 1's pass as bind leaves it (Runner._pass): kinematics and rnea (None with a diagnostic model), the
# model's pinocchio model and data, q_r, q_r-dot, q_r-ddot and the torque array RNEA's result is read from.
C1Pass = tuple[Callable[..., object], Callable[..., object] | None, Any, Any, np.ndarray, np.ndarray, np.ndarray,
               np.ndarray]


class StepLog(dict):
    """The per-step log: name -> (rows, width) array, as LOG_FIELDS. The arrays are column views of one buffer
    `rows` (rows, LOG_ROW's length), so that a step writes its row in one call (kernel.log_row)."""

    def __init__(self, rows: int, n: int, fill: float = np.nan):
        self.rows = np.full((rows, LOG_ROW.size(n)), fill)
        super().__init__(LOG_ROW.read(self.rows, n))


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


def _divergence_message(code: int, t: float, qd, p_target, p) -> str:
    if code == 1:
        return f"non-finite state or torque at t = {t:.3f} s"
    if code == 2:
        return f"joint speed {np.abs(qd).max():.1f} rad/s > {MAX_JOINT_SPEED} at t = {t:.3f} s"
    return f"hand error {np.linalg.norm(p_target - p):.3f} m > {MAX_TASK_ERROR} m at t = {t:.3f} s"


def param_set(robot: Robot, name: str | None) -> dict | None:
    return load_params(params_file(robot, name), robot.joint_names) if name else None


class Runner:
    """A run's state: plant, sensing, delay line, actuator, controller and task clock. controller: a built-in's
    number 1-8, or a LawSpec (control.external: a law from a file), run through the same step.

    The step's arithmetic is compiled (run.kernel): the arrays it reads and writes are bound once into its tables
    (`_bind`, again after a reset, a switch, a new task or another log), and its state (the delay line, the
    actuator, the sensors' filters and noise) lives in preallocated arrays."""

    def __init__(self, robot: Robot, preset: Preset, controller, gains: Gains, task: Task,
                 params: str | None = None, seed: int = 0, push: Push | None = None,
                 replay: PushReplay | None = None):
        prepare()  # the process's step, chosen before any of its functions runs (compiled or reference)
        self.robot, self.preset, self.seed, self.push, self.replay = robot, preset, seed, push, replay
        self.sim = Simulation(robot, plant_params(robot, preset, seed), preset.payload,
                              param_set(robot, preset.plant_friction),
                              preset.plant_bias(robot.n), preset.coulomb_scale)
        self.decim = decimation(preset.control_rate, self.sim.dt)
        self.model = controller_model(robot, params or preset.model_params, preset.model_error, seed,
                                      preset.mass_matrix_error, preset.gravity_error)
        if preset.model_from_plant:  # an ablation (studies.ablate): some of the model's terms are the plant's
            from_plant(self.model, self.sim, preset.model_from_plant)
        self.controller, self.gains = controller, gains
        self.ctrl = build_controller(controller, self.model, gains, preset.derivative_cutoff,
                                     preset.anchored_reference, self._clock)
        self.task = task
        self.dt_control = self.sim.dt * self.decim
        n = robot.n
        self.x_d = np.zeros(TARGET_SIZE)  # the packed target of the present step (Task.vector_into)
        self.tau = np.zeros(n)  # the command the delay line hands the actuator [N m]
        self.tau_new = np.zeros(n)  # the command of the present control tick, before the delay line [N m]
        self._reference = np.zeros((3, n))  # controller 1: q_r-dot, q_r-ddot and RNEA's torque at the reference
        self._c1: C1Pass | None = None  # controller 1's pass, bound (bind): its two pinocchio calls and their arrays
        # the others' pass, bound (bind): computeAllTerms on its model, data and the measurement
        self._terms: Callable[[], object] | None = None
        # the same, where step calls it itself (bind): a built-in law of 2-8 on exact readings
        self._law_pass: Callable[[], object] | None = None
        self._perturbation = self.sim.perturbation().copy()  # what the step's log row records of a push
        self.par = kernel.blank_par()  # the bound run's constants (kernel.PARS); far_is_divergence's flag
        self._log: StepLog | None = None  # the log the tables are bound to (None: bind at the next step)
        self.reset()

    @property
    def far_is_divergence(self) -> bool:
        """A hand beyond MAX_TASK_ERROR of its target ends the run; the live lab's arms set False: an arm pulled
        that far by a drag is far, not unstable (live/arm.py)."""
        return self.par[kernel.FAR] != 0.0

    @far_is_divergence.setter
    def far_is_divergence(self, far: bool) -> None:
        self.par[kernel.FAR] = 1.0 if far else 0.0

    def reset(self) -> None:
        """Back to the default posture at rest, sim time 0, fresh sensing, actuator and delay line."""
        sim, n = self.sim, self.robot.n
        sim.reset(self.robot.q_default)
        self.sensing = Sensing(self.preset, n, sim.dt, np.random.default_rng(self.seed))
        self.sensing.reset(sim.q(), sim.qd())
        self.actuator = Actuator(self.preset.actuator_tau, n, sim.dt, sim.tau_max)
        self.center, self.quat0 = sim.hand_position(), sim.hand_quat()
        self._pending = np.zeros((max(self.preset.delay, 1), n))  # the delay line: commands not yet applied
        self.counters = np.zeros(kernel.COUNTERS, np.int64)  # noise row, the delay line's head and start
        if self.sensing.sigma:
            self.sensing.refill()  # the first block of noise (the step reads it from row 0)
        self.tau[:] = 0.0
        self.k = 0
        self.task_start = 0.0
        self.saturated_now = False
        self._pushing = False
        self._old = None  # the previous controller while a switch cross-fades
        self._last_meas = (sim.q(), sim.qd())
        self.ctrl.reset(sim.q(), sim.qd())
        self._log = None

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
        self._log = None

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
        self._log = None

    def set_task(self, task: Task) -> None:
        """Start `task` now, centred where the current task is centred."""
        self.task, self.task_start = task, self.t
        self._log = None

    def _phase(self, t: float) -> float:
        """Task time at sim time t."""
        tt = t - self.task_start
        return tt % self.task.duration if self.task.loop else tt

    def target(self, t: float) -> Target:
        return self.task.target(self._phase(t), self.center, self.quat0)

    def step(self, log: StepLog, row: int) -> tuple[bool, str]:
        """One physics step; writes the row's values (LOG_FIELDS) into `log`; returns divergence."""
        if log is not self._log:
            self._bind(log)
        sim, k = self.sim, self.k
        if self.push is not None or self.replay is not None or sim.push_active or self._perturbed:
            self._perturb(k * sim.dt)
        self._last_meas = self._meas
        if k % self.decim:
            status = finish_stage(self._ptr, self.par, self.counters, k, row, NO_LAW)
        elif self._law_pass is not None:  # a built-in law on exact readings, controllers 2-8: the pass, the rest
            try:
                self._law_pass()
                status = finish_stage(self._ptr, self.par, self.counters, k, row, LAW)
            except (np.linalg.LinAlgError, FloatingPointError) as err:
                status = self._failed(err, k, row, 0)  # (LawError: only from an own law, in _tick)
        else:
            status = self._tick(k, row)
        if status & UNUSUAL:
            bad = self._unusual(status, k)
            if bad is not None:
                return True, bad
        sim.advance()
        self.saturated_now = status & SATURATED != 0  # the command was clipped
        self.k = k + 1
        return False, ""

    def _unusual(self, status: int, k: int) -> str | None:
        """A step's status with more than a clipped command: the noise block refilled; the divergence message if
        the law failed or the run diverged (a hand beyond MAX_TASK_ERROR only where far_is_divergence)."""
        if status & REFILL:
            self.sensing.refill()
            self.counters[kernel.NOISE_ROW] = 0
        code, sim = status & 15, self.sim
        if status & LAW_FAILED:
            return self._failure
        if code and (code != 3 or self.par[kernel.FAR] != 0.0):
            return _divergence_message(code, k * sim.dt, sim.qd_now, self.x_d[P_D], sim.hand_xpos)
        return None

    def _tick(self, k: int, row: int) -> int:
        """A control tick: the sensors (if the preset has a sensing model), the pass, the law and the rest of the
        step (kernel.finish_stage); a law that raises gives the present command again and stops the run."""
        ptr, par, iv = self._ptr, self.par, self.counters
        sensed = 0 if self.sensing.ideal else SENSED
        status = sense_stage(ptr, par, iv) if sensed else 0
        try:
            if self._mode == LAW:
                self._pass(k)
            else:
                self.task.vector_into(self.x_d, self._phase(k * self.sim.dt), self.center, self.quat0)
                self.tau_new[:] = self._given()
            return status | finish_stage(ptr, par, iv, k, row, self._mode | sensed)
        except (np.linalg.LinAlgError, FloatingPointError, LawError) as err:  # LawError: an external law's
            return status | self._failed(err, k, row, sensed)

    def _failed(self, err: Exception, k: int, row: int, sensed: int) -> int:
        """The law raised at step k: the present command again, and the run stops (LAW_FAILED)."""
        self._failure = f"controller failed at t = {k * self.sim.dt:.3f} s: {err}"
        return finish_stage(self._ptr, self.par, self.counters, k, row, FAILED | sensed)

    def _pass(self, k: int) -> None:
        """The pinocchio pass of the bound built-in law at the measured state: controller 1's kinematics, its
        reference (kernel.reference_stage) and RNEA at it; the others' computeAllTerms."""
        q, qd = self._meas
        if self._c1 is None:
            if self._terms is None:  # a diagnostic model
                self.model.update(q, qd)
            else:
                self._terms()  # ControllerModel.update at the measured state, bound once (bind)
            return
        kinematics, rnea, model, data, q_r, qd_r, qdd_r, tau_id = self._c1  # bound once (bind)
        kinematics(model, data, q)
        kernel.reference_stage(self._ptr, self.par, k)
        if rnea is not None:
            rnea(model, data, q_r, qd_r, qdd_r)  # into pinocchio's data.tau, bound as TAU_ID
        else:  # a diagnostic model: its M or its g
            tau_id[:] = self.model.inverse_dynamics(q_r, qd_r, qdd_r)

    def _given(self) -> np.ndarray:
        """The command of a law stepped from Python (an own law), or of a switch's cross-fade."""
        q_meas, qd_meas = self._meas
        x_d, m, dt = self.x_d, self.task.m, self.dt_control
        tau_new = self.ctrl.command(q_meas, qd_meas, x_d, m, dt)
        if self._old is not None:  # cross-fade after a switch
            self._blend += 1
            w = self._blend / self._blend_n
            tau_new = w * tau_new + (1.0 - w) * self._old.command(q_meas, qd_meas, x_d, m, dt)
            if self._blend >= self._blend_n:
                self._old = None
                self._log = None  # the new law alone from the next tick: bound again
        return tau_new

    def _perturb(self, t: float) -> None:
        """A scripted push or a replay acts on the plant; the log row records what the coming step applies."""
        sim = self.sim
        if self.push is not None:
            active = self.push.active(t)
            if active and not self._pushing:
                sim.set_push(self.push.body, self.push.point, self.push.force)
            elif self._pushing and not active:
                sim.clear_push()
            self._pushing = active
        if self.replay is not None:
            self.replay.apply(sim, t)
        self._perturbation[:] = sim.perturbation()
        self._perturbed = sim.push_active

    def _bind(self, log: StepLog) -> None:
        """The compiled step's tables (run.kernel) for the present plant, sensing, law, task and `log`; the
        step is chosen before (step.prepare: compiled, or the reference step)."""
        self._perturbation[:] = self.sim.perturbation()
        self._perturbed = self.sim.push_active
        tables, self._mode, self._meas = bind(self, log)
        self._ptr, self._tables, self._log, self._failure = tables.ptr, tables, log, ""


def bind(runner: Runner, log: StepLog):
    """(kernel.StepTables, finish_stage's mode for a tick, the measured q and q-dot arrays) of `runner`: its arrays
    by slot, its constants into runner.par."""
    K = kernel
    sim, sensing, ctrl, task = runner.sim, runner.sensing, runner.ctrl, runner.task
    model, n = runner.model, runner.robot.n
    built_in = isinstance(ctrl, Controller) and runner._old is None
    size = n * task.m if ctrl.number == 3 else n
    mem, conf = ctrl.derivative.buffers(size, runner.dt_control) if built_in else (None, None)
    M_upper, nle, J_world, dJ_world, R_joint, p_joint, R_frame, p_frame = model.raw
    qd_r, qdd_r, tau_id = runner._reference
    runner._c1, terms = None, model.terms_pass()
    if built_in and ctrl.number == 1:
        ctrl.qd_r = qd_r  # what its command leaves there (VelocityIntegrated.command)
        kinematics, rnea, pin_model, pin_data, tau = model.reference_pass()  # bound once (Runner._pass)
        runner._c1 = (kinematics, rnea, pin_model, pin_data, ctrl.q_r, qd_r, qdd_r, tau_id)
        tau_id = tau_id if tau is None else tau  # RNEA's torque read where pinocchio leaves it
    arrays = {K.Q: sim.q_now, K.QD: sim.qd_now, K.HAND_XPOS: sim.hand_xpos, K.HAND_XMAT: sim.hand_xmat,
              K.ELBOW: sim.elbow_xpos, K.CTRL: sim._ctrl, K.QFRC: sim._qfrc, K.TAU_MAX: sim.tau_max,
              K.VISCOUS: sim.viscous, K.COULOMB: sim.coulomb, K.BIAS: sim.torque_bias,
              K.M_UPPER: M_upper, K.NLE: nle, K.J_WORLD: J_world, K.DJ_WORLD: dJ_world, K.R_JOINT: R_joint,
              K.P_JOINT: p_joint, K.R_FRAME: R_frame, K.P_FRAME: p_frame,
              K.S_CONF: sensing.conf, K.S_MEM: sensing.mem, K.S_OUT: sensing.out, K.NOISE: sensing.noise,
              K.X_D: runner.x_d, K.CENTER: runner.center, K.QUAT0: runner.quat0,
              K.GAINS: ctrl.gain_vector if built_in else None, K.D_MEM: mem, K.D_CONF: conf,
              K.Q_R: getattr(ctrl, "q_r", None) if built_in else None, K.QD_R: qd_r, K.QDD_R: qdd_r,
              K.TAU_ID: tau_id, K.PENDING: runner._pending, K.TAU: runner.tau, K.TAU_NEW: runner.tau_new,
              K.ACT_TAU: runner.actuator.tau, K.PERTURBATION: runner._perturbation, K.ROWS: log.rows,
              K.WORK: np.zeros(work_size(n)) if built_in else None}
    par = runner.par
    for slot, value in ((K.N, n), (K.DT, sim.dt), (K.DECIM, runner.decim), (K.NUMBER, ctrl.number or 0),
                        (K.M, task.m), (K.DT_CONTROL, runner.dt_control), (K.DURATION, task.duration),
                        (K.LOOP, task.loop), (K.PATTERN, task.pattern), (K.PARAM, task.param),
                        (K.TASK_START, runner.task_start), (K.ORIENTATION, task.orientation),
                        (K.ACT_K, runner.actuator.k), (K.DELAY, runner.preset.delay), (K.IDEAL, sensing.ideal),
                        (K.SIGMA, sensing.sigma), (K.PASSIVE, sim._passive),
                        (K.ANCHORED, getattr(ctrl, "anchored_reference", False)), (K.D_SIZE, size),
                        (K.LOG_ROWS, log.rows.shape[0])):
        par[slot] = float(value)
    meas = (sim.q_now, sim.qd_now) if sensing.ideal else (sensing.out[0], sensing.out[1])
    runner._terms = partial(terms[0], terms[1], terms[2], *meas) if terms is not None else None
    runner._law_pass = runner._terms if built_in and sensing.ideal and runner._c1 is None else None
    return K.table(arrays, par, runner.counters), (K.LAW if built_in else K.GIVEN), meas
