"""The closed-loop step's compiled part (numba): everything of Runner.step but the pinocchio pass and MuJoCo's
step, in two calls around the pass,

    sense_stage   (a control tick with a sensing model) the joints as the sensors read them: what the pass takes
    finish_stage  sensing (if not done), the task's target, the law on the pass, the delay line, the actuator's
                  clip and lag, the step's log row, the divergence check and the torque into MjData

and, for controller 1, `reference_stage` between its kinematics pass and its RNEA at the reference. Each stage is
the functions the step called one by one before (Sensing's `sense`, `target_vector`, the laws' `*_on_pass`,
`_clip_lag`, the log row, `actuate`), now called from one compiled function: the numbers are the same
(tests/test_step_kernel.py compares every log column, bitwise, with the stages called one at a time).

Every array a stage reads or writes is preallocated by its owner (MjData, pinocchio's data, Sensing, Actuator,
the law, the run's log) and handed over once, as its address, in a table `ptr` (int64, one slot per array, named
below); `par` holds the step's constants (float64), `iv` its counters (int64). A stage's one call then costs one
crossing into compiled code instead of one per array (about 0.1 us each). `bind(runner, log)` builds the tables;
the owners keep the arrays alive and in place (the runner holds them in `StepTables.keep`). The packed arrays among
them, the target (X_D), the gains (GAINS) and the log's rows (ROWS), are read by their layouts (model.packed:
TARGET, GAINS, LOG_ROW), as Python packs them: no offset here is a literal.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numba import carray, farray, njit

from ..control.kernels import (
    hsu_on_pass_in,
    integrated_reference_in,
    joint_pd_into,
    law_on_pass_in,
    velocity_on_pass_in,
)
from ..control.tasks import target_vector
from ..control.work import pointer, work_size
from ..model.compiled import refresh
from ..model.packed import (
    GAINS_ALL,
    P_D,
    PERTURBATION_SIZE,
    QUAT_D,
    ROW_ALL,
    ROW_ELBOW,
    ROW_P,
    ROW_P_TARGET,
    ROW_PERTURBATION,
    ROW_Q,
    ROW_QD,
    ROW_QUAT,
    ROW_QUAT_TARGET,
    ROW_TAU,
    ROW_TAU_CMD,
    TARGET_SIZE,
    at,
    length,
)
from ..model.spatial import quat_from_rotation_into
from ..plant.sensing import sense
from ..plant.simulation import actuate, clip

_OPT = dict(cache=True, nogil=True)

# -- the address table's slots: one per array --------------------------------------------------------------------
(Q, QD, HAND_XPOS, HAND_XMAT, ELBOW, CTRL, QFRC,  # MjData: the state (live), what the step writes
 TAU_MAX, VISCOUS, COULOMB, BIAS,  # the plant's constants (Simulation)
 M_UPPER, NLE, J_WORLD, DJ_WORLD, R_JOINT, P_JOINT, R_FRAME, P_FRAME,  # pinocchio's pass (ControllerModel.raw)
 S_CONF, S_MEM, S_OUT, NOISE,  # Sensing's buffers
 X_D, CENTER, QUAT0,  # the packed target (packed.TARGET), the task's centre and start orientation
 GAINS, D_MEM, D_CONF, Q_R, QD_R, QDD_R, TAU_ID,  # the law's gains, derivative state, controller 1's reference
 PENDING, TAU, TAU_NEW, ACT_TAU, PERTURBATION, ROWS,  # delay line, its output, the law's command, actuator, log
 WORK,  # the law's workspace (control.work): what it computes during a step
 SLOTS) = range(41)

# -- par: the constants of the bound run (float64) ---------------------------------------------------------------
(N, DT, DECIM, NUMBER, M, DT_CONTROL, DURATION, LOOP, PATTERN, PARAM, TASK_START, ORIENTATION, ACT_K, DELAY,
 IDEAL, SIGMA, PASSIVE, FAR, ANCHORED, D_SIZE, LOG_ROWS, PARS) = range(22)

# -- iv: the counters (int64), kept across rebinds of one run ---------------------------------------------------
NOISE_ROW, DELAY_HEAD, DELAY_STARTED, COUNTERS = range(4)

NOISE_BLOCK = 1080  # rows of joint noise drawn at once (plant.sensing.NOISE_BLOCK)

# finish_stage's modes and the status bits it returns (the low bits: the divergence code, runner._divergence)
NO_LAW, LAW, GIVEN, FAILED = 0, 1, 2, 3  # no control tick; the law here; tau_new given; the law raised
SENSED = 4  # added to a mode: sense_stage ran already this step
SATURATED, REFILL, LAW_FAILED = 16, 32, 64  # the command was clipped; the noise block is used up (Runner refills
#                                            it); the law raised (FAILED)


# -- the step's log row and its divergence check (Runner.step's LOG_FIELDS) --------------------------------------
MAX_JOINT_SPEED = 50.0  # [rad/s] far beyond the arm's hydraulics
MAX_TASK_ERROR = 0.5  # [m] beyond any tracking error of a working controller


@njit(**_OPT)
def divergence(q, qd, tau, p_target, p) -> int:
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


@njit(**_OPT)
def log_row(rows, row, q, qd, tau, applied, hand_xpos, hand_xmat, x_d, orientation, quat0, elbow,
            perturbation) -> int:
    """The step's row of packed.LOG_ROW (q, qd, tau_cmd, tau, p, p_target, quat, quat_target, elbow, and the
    perturbation: force, point, link, local) into rows[row], from the packed target x_d (packed.TARGET); returns
    the divergence code (divergence) of the state and the command."""
    n = q.shape[0]
    r = rows[row]
    r[at(ROW_Q, n)], r[at(ROW_QD, n)], r[at(ROW_TAU_CMD, n)], r[at(ROW_TAU, n)] = q, qd, tau, applied
    r[at(ROW_P, n)], r[at(ROW_P_TARGET, n)] = hand_xpos, x_d[P_D]
    quat_from_rotation_into(hand_xmat.reshape(3, 3), r[at(ROW_QUAT, n)])
    r[at(ROW_QUAT_TARGET, n)] = x_d[QUAT_D] if orientation else quat0
    r[at(ROW_ELBOW, n)] = elbow
    r[at(ROW_PERTURBATION, n)] = perturbation
    return divergence(q, qd, tau, x_d[P_D], hand_xpos)


@njit(**_OPT)
def vec(ptr, slot, size):
    """The float64 vector (size,) at ptr[slot]."""
    return carray(pointer(ptr[slot]), (size,), dtype=np.float64)


@njit(**_OPT)
def mat(ptr, slot, rows, cols):
    """The C-ordered float64 matrix (rows, cols) at ptr[slot]."""
    return carray(pointer(ptr[slot]), (rows, cols), dtype=np.float64)


@njit(**_OPT)
def fmat(ptr, slot, rows, cols):
    """The Fortran-ordered float64 matrix (rows, cols) at ptr[slot] (pinocchio's Eigen buffers)."""
    return farray(pointer(ptr[slot]), (rows, cols), dtype=np.float64)


@njit(**_OPT)
def measured(ptr, par):
    """q, q-dot as the controller is told them: the sensors' output, or (no sensing model) the state itself."""
    n = int(par[N])
    if par[IDEAL] != 0.0:
        return vec(ptr, Q, n), vec(ptr, QD, n)
    out = mat(ptr, S_OUT, 3, n)
    return out[0], out[1]


@njit(**_OPT)
def sense_stage(ptr, par, iv) -> int:
    """One reading of the joints (plant.sensing.Sensing.measure): noise row by row from the drawn block; REFILL
    when the block is used up."""
    n = int(par[N])
    q, qd, out = vec(ptr, Q, n), vec(ptr, QD, n), mat(ptr, S_OUT, 3, n)
    if par[IDEAL] != 0.0:  # exact readings: the state itself
        out[2] = q
        return 0
    mem = mat(ptr, S_MEM, 9, n)
    if par[SIGMA] != 0.0:
        if iv[NOISE_ROW] >= NOISE_BLOCK:  # the caller refills the block when told (REFILL)
            raise IndexError("the noise block is used up: refill it (Sensing.refill) and start at row 0")
        row = mat(ptr, NOISE, NOISE_BLOCK, n)[iv[NOISE_ROW]]
        iv[NOISE_ROW] += 1
    else:
        row = mem[0]  # unread
    sense(q, qd, row, mem, vec(ptr, S_CONF, 8), out)
    return REFILL if par[SIGMA] != 0.0 and iv[NOISE_ROW] == NOISE_BLOCK else 0


@njit(**_OPT)
def task_target(ptr, par, k) -> None:
    """The packed target at step k (Task.vector_into at the task's phase: Runner._phase)."""
    tt = k * par[DT] - par[TASK_START]
    phase = tt % par[DURATION] if par[LOOP] != 0.0 else tt
    target_vector(int(par[PATTERN]), par[PARAM], phase, vec(ptr, CENTER, 3), vec(ptr, QUAT0, 4),
                  par[ORIENTATION] != 0.0, vec(ptr, X_D, TARGET_SIZE))


@njit(**_OPT)
def law(ptr, par):
    """tau of the bound controller on the pass (its `command` without the pass), a view of the law's workspace:
    4-8 law_on_pass_in, 2 and 3 their own kernels, 1 its eq. (14) on the inverse dynamics at the reference
    (reference_stage, then RNEA)."""
    n, m, number = int(par[N]), int(par[M]), int(par[NUMBER])
    q, qd = measured(ptr, par)
    x_d, gains = vec(ptr, X_D, TARGET_SIZE), vec(ptr, GAINS, length(GAINS_ALL, n))
    work = vec(ptr, WORK, work_size(n))
    if number == 1:
        return joint_pd_into(vec(ptr, TAU_ID, n), vec(ptr, Q_R, n), vec(ptr, QD_R, n), q, qd, gains, work[:n])
    raw = (fmat(ptr, M_UPPER, n, n), vec(ptr, NLE, n), fmat(ptr, J_WORLD, 6, n), fmat(ptr, DJ_WORLD, 6, n),
           fmat(ptr, R_JOINT, 3, 3), vec(ptr, P_JOINT, 3), mat(ptr, R_FRAME, 3, 3), vec(ptr, P_FRAME, 3))
    if number >= 4:
        return law_on_pass_in(work, number, *raw, x_d, m, gains, q, qd)
    mem, conf = mat(ptr, D_MEM, 5, int(par[D_SIZE])), vec(ptr, D_CONF, 7)
    if number == 2:
        return velocity_on_pass_in(work, *raw, x_d, m, gains, q, qd, par[DT_CONTROL], mem, conf)
    return hsu_on_pass_in(work, *raw, x_d, m, gains, q, qd, par[DT_CONTROL], mem, conf)


@njit(**_OPT)
def reference_stage(ptr, par, k) -> None:
    """Controller 1's reference on its kinematics pass (VelocityIntegrated.command up to its RNEA) at step k: the
    target, q_r anchored at the measured q if asked, q_r-dot, q_r-ddot and eq. (13)'s integration
    (kernels.integrated_reference)."""
    n, m = int(par[N]), int(par[M])
    task_target(ptr, par, k)
    q, _ = measured(ptr, par)
    q_r = vec(ptr, Q_R, n)
    if par[ANCHORED] != 0.0:
        q_r[:] = q
    raw = (fmat(ptr, J_WORLD, 6, n), fmat(ptr, R_JOINT, 3, 3), vec(ptr, P_JOINT, 3), mat(ptr, R_FRAME, 3, 3),
           vec(ptr, P_FRAME, 3))
    qd_r, qdd_r = integrated_reference_in(vec(ptr, WORK, work_size(n)), *raw, vec(ptr, X_D, TARGET_SIZE), m,
                                          vec(ptr, GAINS, length(GAINS_ALL, n)), q, par[DT_CONTROL], q_r,
                                          mat(ptr, D_MEM, 5, n), vec(ptr, D_CONF, 7))
    vec(ptr, QD_R, n)[:] = qd_r
    vec(ptr, QDD_R, n)[:] = qdd_r


@njit(**_OPT)
def delayed(ptr, par, iv, tau_new, tau) -> None:
    """The delay line (plant.actuation.DelayLine): tau = the command of `delay` ticks ago; the first command also
    fills the line."""
    d, n = int(par[DELAY]), int(par[N])
    if d == 0:
        tau[:] = tau_new
        return
    pending = mat(ptr, PENDING, d, n)
    if iv[DELAY_STARTED] == 0:
        for i in range(d):
            pending[i] = tau_new
        iv[DELAY_STARTED] = 1
    h = iv[DELAY_HEAD]
    tau[:] = pending[h]
    pending[h] = tau_new
    iv[DELAY_HEAD] = (h + 1) % d


@njit(**_OPT)
def command_stage(ptr, par, iv, k, mode) -> None:
    """A control tick's command into the delay line: the law's (LAW), Python's (GIVEN: an own law, a switch's
    cross-fade) or, where the law raised (FAILED), the present command again; at step 0 the actuator starts at
    it (the arm was being held)."""
    n = int(par[N])
    tau_new = vec(ptr, TAU_NEW, n)
    if mode == LAW:
        tau_new[:] = law(ptr, par)
    elif mode == FAILED:
        tau_new[:] = vec(ptr, TAU, n)
    if k == 0:
        act, tau_max = vec(ptr, ACT_TAU, n), vec(ptr, TAU_MAX, n)
        for i in range(n):
            act[i], _ = clip(tau_new[i], tau_max[i])
    delayed(ptr, par, iv, tau_new, vec(ptr, TAU, n))


@njit(**_OPT)
def clip_lag(ptr, par) -> bool:
    """The actuator (plant.actuation.Actuator): tau clipped to the DAC's range, then lagged; whether clipped."""
    n = int(par[N])
    tau, act, tau_max, lag = vec(ptr, TAU, n), vec(ptr, ACT_TAU, n), vec(ptr, TAU_MAX, n), par[ACT_K]
    saturated = False
    for i in range(n):
        c, clipped = clip(tau[i], tau_max[i])
        saturated |= clipped
        act[i] = c if lag == 1.0 else act[i] + lag * (c - act[i])
    return saturated


@njit(**_OPT)
def finish_stage(ptr, par, iv, k, row, mode) -> int:
    """The rest of step k after the pass: sensing (unless SENSED), target, the command (command_stage, at a
    tick), the actuator, the log row rows[row] with its divergence code, and, unless it diverged (or the law
    failed), the applied torque and friction into MjData. Returns the code | SATURATED | REFILL."""
    n = int(par[N])
    status = 0 if mode & SENSED else sense_stage(ptr, par, iv)
    mode &= 3
    task_target(ptr, par, k)
    if mode != NO_LAW:
        command_stage(ptr, par, iv, k, mode)
    saturated = clip_lag(ptr, par)
    q, qd, tau, applied = vec(ptr, Q, n), vec(ptr, QD, n), vec(ptr, TAU, n), vec(ptr, ACT_TAU, n)
    code = log_row(mat(ptr, ROWS, int(par[LOG_ROWS]), length(ROW_ALL, n)), row, q, qd, tau, applied,
                   vec(ptr, HAND_XPOS, 3), vec(ptr, HAND_XMAT, 9), vec(ptr, X_D, TARGET_SIZE), par[ORIENTATION] != 0.0,
                   vec(ptr, QUAT0, 4), vec(ptr, ELBOW, 3), vec(ptr, PERTURBATION, PERTURBATION_SIZE))
    if mode == FAILED:
        return code | status | LAW_FAILED
    if code != 0 and (code != 3 or par[FAR] != 0.0):
        return code | status
    actuate(applied, vec(ptr, TAU_MAX, n), vec(ptr, CTRL, n), qd, vec(ptr, VISCOUS, n), vec(ptr, COULOMB, n),
            vec(ptr, BIAS, n), vec(ptr, QFRC, n), par[PASSIVE] != 0.0)
    if saturated and mode != NO_LAW:
        status |= SATURATED
    return code | status


def address(a: np.ndarray, order: str = "C") -> int:
    """a's data address, after checking that it is float64 and contiguous in `order` (what the stage reads)."""
    flag: Literal["C_CONTIGUOUS", "F_CONTIGUOUS"] = "C_CONTIGUOUS" if order == "C" else "F_CONTIGUOUS"
    if a.dtype != np.float64 or not a.flags[flag]:
        raise ValueError(f"a step table's array must be float64 and {order}-contiguous, got {a.dtype}, "
                         f"{a.flags}")
    return a.ctypes.data


@dataclass(eq=False)
class StepTables:
    """A bound run: the address table, the constants, the counters and the arrays they point into (kept alive)."""

    ptr: np.ndarray  # (SLOTS,) int64
    par: np.ndarray  # (PARS,) float64
    iv: np.ndarray  # (COUNTERS,) int64
    keep: dict  # slot -> the array at its address


def table(arrays: dict, par: np.ndarray, iv: np.ndarray) -> StepTables:
    """StepTables from {slot: array} (every slot filled: a missing one is a zero-size placeholder); the
    pinocchio slots and controller 1's D_MEM are Fortran- or C-ordered as they come."""
    ptr = np.zeros(SLOTS, np.int64)
    keep = {}
    for slot in range(SLOTS):
        a = arrays.get(slot)
        if a is None:
            a = np.zeros(1)
        order = "F" if slot in (M_UPPER, J_WORLD, DJ_WORLD, R_JOINT) else "C"
        ptr[slot], keep[slot] = address(a, order), a
    return StepTables(ptr, par, iv, keep)


def blank_par() -> np.ndarray:
    par = np.zeros(PARS)
    par[FAR] = 1.0
    return par



STAGES = (sense_stage, finish_stage, reference_stage)  # the compiled step (run.build builds it)
_SIGNATURES = ("int64(int64[::1], float64[::1], int64[::1])",
               "int64(int64[::1], float64[::1], int64[::1], int64, int64, int64)",
               "none(int64[::1], float64[::1], int64)")


# numba's cache follows the sources the stages compile in (model.compiled)
refresh(__name__, *(f"opspace_lab.{m}" for m in ("control.kernels", "control.linalg", "control.work", "control.tasks",
                                                  "model.dynamics", "model.filters", "model.packed", "model.spatial",
                                                  "plant.sensing", "plant.simulation")))
