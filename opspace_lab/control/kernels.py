"""The laws' per-step arithmetic, compiled (numba): one function per equation block, on fixed small sizes
(n = 7 joints, m = 3 or 6 task dimensions), with the paper's equation numbers.

Why compiled: each numpy call on a 3x3 to 7x7 array costs about a microsecond of Python overhead, which is more
than its arithmetic; a law is a few dozen of them. Here a law is one call (bench --perf: the step's cost against
a bare mj_step). Each kernel's readable numpy form, written from the paper's equations, is in tests/numpy_laws.py;
tests/test_kernels.py checks that they agree on random states.

A law computes into its workspace (control.work: named views of one preallocated buffer, no array made per step)
and returns a view of it; the compiled step (run.kernel) hands it the run's buffer. The entries called from
Python (`law_on_pass`, `velocity_on_pass`, `hsu_on_pass`, `integrated_reference`) run the same code on a fresh
buffer and copy their result out.

The packed arguments (built once, outside the step) are read by name, never by offset, through their layouts
(model.packed, one table of (name, size) each, that the packing reads too):
    gains  (13 + 5 n,): packed.GAINS (gain_vector); task_gains gives Kp, Kd, Ko, Ka (3,), joint_gains gives Kqp,
           Kqd, Kw, q_rest, KN (n,) and alpha
    target (19,): packed.TARGET (Target.vector()), read through P_D, V_D, A_D, QUAT_D, OMEGA_D, OMEGADOT_D
    twist, xr (6,): packed.SPATIAL, [linear; angular] (LINEAR, ANGULAR)
Every law's torque passes `checked` (NaN or inf raise FloatingPointError) before it leaves its kernel.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..model.compiled import refresh
from ..model.dynamics import hand_kinematics_into, hand_terms_into
from ..model.filters import derivative_step_into
from ..model.packed import (
    A_D,
    ALPHA,
    ANGULAR,
    GAINS,
    GAINS_ALL,
    KA,
    KD,
    KN,
    KO,
    KP,
    KQD,
    KQP,
    KW,
    LINEAR,
    OMEGA_D,
    OMEGADOT_D,
    P_D,
    Q_REST,
    QUAT_D,
    V_D,
    at,
    joints,
)
from .linalg import inertia_weighted_pinv_into, matvec_into, matvec_t_into, null_project_into, pinv_into
from .work import terms_work, work, work_size

_OPT = dict(cache=True, nogil=True)
_INLINE = dict(_OPT, inline="always")  # compiled into its caller: no call, no reference counting of its arrays

# -- the packed gains (packed.GAINS: Kp, Kd, Ko, Ka (3,), alpha, Kqp, Kqd, Kw, q_rest, KN (n,)) ------------------
def gain_vector(gains) -> np.ndarray:
    """Pack a Gains for the kernels by packed.GAINS's names (its fields' names are the Gains attributes)."""
    return GAINS.pack({name: getattr(gains, name) for name in GAINS.names}, gains.q_rest.shape[0])


@njit(**_OPT)
def task_gains(gains):
    """Kp, Kd, Ko, Ka (3,) each: views into the packed gains."""
    return gains[KP], gains[KD], gains[KO], gains[KA]


@njit(**_OPT)
def joint_gains(gains):
    """Kqp, Kqd, Kw, q_rest, KN (n,) each, views into the packed gains, and alpha."""
    n = joints(GAINS_ALL, gains.shape[0])
    return (gains[at(KQP, n)], gains[at(KQD, n)], gains[at(KW, n)], gains[at(Q_REST, n)], gains[at(KN, n)],
            gains[ALPHA])


# -- task-space references (Sections 3 and 4) --------------------------------------------------------------------
@njit(**_INLINE)
def orientation_error_into(quat_d, quat, out):
    """Eq. (72) into out (3,), with the sign of quat chosen so that eta_d eta + eps_d . eps >= 0
    (spatial.orientation_error); returns out."""
    sgn = 1.0
    if quat_d[0] * quat[0] + quat_d[1] * quat[1] + quat_d[2] * quat[2] + quat_d[3] * quat[3] < 0.0:
        sgn = -1.0
    eta_d, eta = quat_d[0], sgn * quat[0]
    ex, ey, ez = sgn * quat[1], sgn * quat[2], sgn * quat[3]
    dx, dy, dz = quat_d[1], quat_d[2], quat_d[3]
    out[0] = eta_d * ex - eta * dx + (dy * ez - dz * ey)
    out[1] = eta_d * ey - eta * dy + (dz * ex - dx * ez)
    out[2] = eta_d * ez - eta * dz + (dx * ey - dy * ex)
    return out


@njit(**_OPT)
def orientation_error(quat_d, quat):
    """Eq. (72) (orientation_error_into on a fresh array)."""
    return orientation_error_into(quat_d, quat, np.empty(3))


@njit(**_INLINE)
def acceleration_reference_into(p, twist, quat, target, gains, xr, e_o):
    """x_r-ddot of eq. (26), with orientation eqs. (77)-(79), into xr (m,): [pdd_r; omegad_r]; twist = [v; omega];
    e_o (3,): eq. (72)'s error, where m = 6. Returns xr."""
    Kp, Kd, Ko, Ka = task_gains(gains)
    p_d, v_d, a_d = target[P_D], target[V_D], target[A_D]
    pdd_r = xr[LINEAR]
    for i in range(3):  # eq. (77)
        pdd_r[i] = a_d[i] + Kd[i] * (v_d[i] - twist[i]) + Kp[i] * (p_d[i] - p[i])
    if xr.shape[0] == 6:
        omega_d, omegadot_d, omega = target[OMEGA_D], target[OMEGADOT_D], twist[ANGULAR]
        orientation_error_into(target[QUAT_D], quat, e_o)
        omegad_r = xr[ANGULAR]
        for i in range(3):  # eq. (78)
            omegad_r[i] = omegadot_d[i] + Ka[i] * (omega_d[i] - omega[i]) - Ko[i] * e_o[i]
    return xr


@njit(**_OPT)
def acceleration_reference(p, twist, quat, target, gains, m):
    """x_r-ddot of eq. (26) (acceleration_reference_into on fresh arrays): (m,)."""
    return acceleration_reference_into(p, twist, quat, target, gains, np.empty(m), np.empty(3))


@njit(**_INLINE)
def velocity_reference_into(p, quat, target, gains, xr, e_o):
    """x_r-dot of eq. (10), with orientation eqs. (74)-(76), into xr (m,): [p_d' + Kp (p_d - p); omega_d - Ko e_o];
    e_o (3,) as in acceleration_reference_into. Returns xr."""
    Kp, _, Ko, _ = task_gains(gains)
    p_d, v_d = target[P_D], target[V_D]
    pd_r = xr[LINEAR]
    for i in range(3):  # eq. (74)
        pd_r[i] = v_d[i] + Kp[i] * (p_d[i] - p[i])
    if xr.shape[0] == 6:
        omega_d = target[OMEGA_D]
        orientation_error_into(target[QUAT_D], quat, e_o)
        omega_r = xr[ANGULAR]
        for i in range(3):  # eq. (75)
            omega_r[i] = omega_d[i] - Ko[i] * e_o[i]
    return xr


@njit(**_OPT)
def velocity_reference(p, quat, target, gains, m):
    """x_r-dot of eq. (10) (velocity_reference_into on fresh arrays): (m,)."""
    return velocity_reference_into(p, quat, target, gains, np.empty(m), np.empty(3))


@njit(**_INLINE)
def null_command_into(q, qd, gains, out):
    """-K_qd q-dot - alpha grad g, grad g = K_w (q - q_rest) of eq. (9), into out (n,): the null-space term of eqs.
    (40), (46), (55), (60), (66) (xi_2, tau_null, q0-ddot). Returns out."""
    _, Kqd, Kw, q_rest, _, alpha = joint_gains(gains)
    for i in range(q.shape[0]):
        out[i] = -Kqd[i] * qd[i] - alpha * Kw[i] * (q[i] - q_rest[i])
    return out


@njit(**_OPT)
def null_command(q, qd, gains):
    """Eq. (9)'s null-space term (null_command_into on a fresh array)."""
    return null_command_into(q, qd, gains, np.empty(q.shape[0]))


@njit(**_INLINE)
def task_error(w):
    """w.e <- x_r-ddot - J-dot q-dot (w.xr - w.dJdq), the task acceleration every acceleration law maps; returns
    w.e."""
    for i in range(w.e.shape[0]):
        w.e[i] = w.xr[i] - w.dJdq[i]
    return w.e


# -- the laws 4-8: each on the workspace's terms (control.work), its torque in w.tau ---------------------------
@njit(**_INLINE)
def _through_M(w, P, xi):
    """M (P (x_r-ddot - J-dot q-dot) + (I - P J) xi) + C + g into w.tau, x_r-ddot in w.xr: eqs. (38)-(39) with
    P = J^+, eqs. (63)-(64) with P = J-bar."""
    qdd = matvec_into(P, task_error(w), w.v)
    null = null_project_into(P, w.J, xi, w.y, w.z)
    for i in range(qdd.shape[0]):
        qdd[i] += null[i]
    tau = matvec_into(w.M, qdd, w.tau)
    for i in range(tau.shape[0]):
        tau[i] += w.h[i]
    return tau


@njit(**_INLINE)
def simplified_acceleration_m(w, target, gains, q, qd):
    """Controller 4, eqs. (38)-(40): tau = M (J^+ (x_r-ddot - J-dot q-dot) + (I - J^+ J) xi_2) + C + g."""
    Jp = pinv_into(w.J, w.JJt, w.X, w.Jp)
    xi2 = null_command_into(q, qd, gains, w.u)  # eq. (40)
    acceleration_reference_into(w.p, w.twist, w.quat, target, gains, w.xr, w.e_o)
    return _through_M(w, Jp, xi2)  # eqs. (38)-(39)


@njit(**_INLINE)
def simplified_acceleration(w, target, gains, q, qd):
    """Controller 5, eqs. (43)-(46): tau = M J^+ (x_r-ddot - J-dot q-dot) + C + g + (I - J^+ J) xi_2."""
    Jp = pinv_into(w.J, w.JJt, w.X, w.Jp)
    acceleration_reference_into(w.p, w.twist, w.quat, target, gains, w.xr, w.e_o)
    qdd_r = matvec_into(Jp, task_error(w), w.v)  # eq. (45)
    xi2 = null_command_into(q, qd, gains, w.u)  # eq. (46)
    null = null_project_into(Jp, w.J, xi2, w.y, w.z)
    tau = matvec_into(w.M, qdd_r, w.tau)
    for i in range(tau.shape[0]):  # eq. (43)
        tau[i] = tau[i] + w.h[i] + null[i]
    return tau


@njit(**_INLINE)
def _minus_projected(w, tau_null):
    """w.z <- J^T J-bar^T tau_null, the part of tau_null that (I - J^T J-bar^T) removes (eqs. (55), (58))."""
    return matvec_t_into(w.J, matvec_t_into(w.Jbar, tau_null, w.y2), w.z)


@njit(**_INLINE)
def gauss(w, target, gains, q, qd):
    """Controller 6, eqs. (50)-(56): tau = J^T F + (I - J^T J-bar^T) tau_null,
    F = M-bar (x_r-ddot - J-dot q-dot) + J-bar^T (C + g)."""
    inertia_weighted_pinv_into(w.J, w.M, w.a, w.MinvJt, w.JMJ, w.Jbar, w.Mbar)  # eq. (50)
    acceleration_reference_into(w.p, w.twist, w.quat, target, gains, w.xr, w.e_o)
    F = matvec_into(w.Mbar, task_error(w), w.F)
    Jbar_h = matvec_t_into(w.Jbar, w.h, w.y)
    for i in range(F.shape[0]):  # eqs. (51)-(53)
        F[i] += Jbar_h[i]
    tau_null = null_command_into(q, qd, gains, w.u)
    removed = _minus_projected(w, tau_null)
    tau = matvec_t_into(w.J, F, w.tau)
    for i in range(tau.shape[0]):  # eq. (55)
        tau[i] = tau[i] + tau_null[i] - removed[i]
    return tau


@njit(**_INLINE)
def dynamical_decoupling(w, target, gains, q, qd):
    """Controller 7, eqs. (58)-(60): tau = C + g + J^T M-bar (x_r-ddot - J-dot q-dot) + (I - J^T J-bar^T) tau_null."""
    inertia_weighted_pinv_into(w.J, w.M, w.a, w.MinvJt, w.JMJ, w.Jbar, w.Mbar)
    acceleration_reference_into(w.p, w.twist, w.quat, target, gains, w.xr, w.e_o)
    F = matvec_into(w.Mbar, task_error(w), w.F)  # eq. (59)
    tau_null = null_command_into(q, qd, gains, w.u)  # eq. (60)
    removed = _minus_projected(w, tau_null)
    JtF = matvec_t_into(w.J, F, w.v)
    tau = w.tau
    for i in range(tau.shape[0]):  # eq. (58)
        tau[i] = w.h[i] + JtF[i] + tau_null[i] - removed[i]
    return tau


@njit(**_INLINE)
def dynamical_decoupling_m(w, target, gains, q, qd):
    """Controller 8, eqs. (63)-(66): tau = M (J-bar (x_r-ddot - J-dot q-dot) + (I - J-bar J) q0-ddot) + C + g."""
    inertia_weighted_pinv_into(w.J, w.M, w.a, w.MinvJt, w.JMJ, w.Jbar, w.Mbar)
    qdd_0 = null_command_into(q, qd, gains, w.u)  # eq. (66)
    acceleration_reference_into(w.p, w.twist, w.quat, target, gains, w.xr, w.e_o)
    return _through_M(w, w.Jbar, qdd_0)  # eqs. (63)-(64)


# -- the references of the laws 1-3 ------------------------------------------------------------------------------
@njit(**_INLINE)
def velocity_reference_joint_into(w, target, gains, q, out):
    """q_r-dot of eq. (11) into out (n,): J^+ x_r-dot - alpha (I - J^+ J) grad g, on w's J, p and quat (w.Jp
    holds J^+ after). Returns out."""
    Jp = pinv_into(w.J, w.JJt, w.X, w.Jp)
    _, _, Kw, q_rest, _, alpha = joint_gains(gains)
    grad = w.u
    for i in range(q.shape[0]):  # eq. (9)
        grad[i] = Kw[i] * (q[i] - q_rest[i])
    xr = velocity_reference_into(w.p, w.quat, target, gains, w.xr, w.e_o)
    null = null_project_into(Jp, w.J, grad, w.y, w.z)
    matvec_into(Jp, xr, out)
    for i in range(out.shape[0]):
        out[i] = out[i] - alpha * null[i]
    return out


def velocity_reference_joint(J, p, quat, target, gains, q):
    """q_r-dot of eq. (11) (velocity_reference_joint_into on a workspace holding J, p and quat)."""
    m, n = J.shape
    buf = np.zeros(work_size(n))
    w = terms_work(buf, np.zeros((n, n)), np.zeros(n), np.vstack((J, np.zeros((6 - m, n)))), np.zeros(6), p, quat,
                   np.zeros(6), m)
    return _velocity_reference_joint(w, target, gains, q, np.empty(n))


@njit(**_OPT)
def _velocity_reference_joint(w, target, gains, q, out):
    return velocity_reference_joint_into(w, target, gains, q, out)


@njit(**_INLINE)
def hsu_acceleration(w, target, gains, q, qd, Jp_dot):
    """Controller 3's q_r-ddot into w.v, eqs. (34)-(35), with xi_1 = -alpha grad g and xi_1-dot = -alpha K_w q-dot,
    J^+ in w.Jp:
    q_r-ddot = J^+ (x_r-ddot - J-dot q-dot) + (I - J^+ J) xi_2,
    xi_2 = J^+-dot J (q-dot - xi_1) + xi_1-dot - K_N (I - J^+ J)(q-dot - xi_1)."""
    _, _, Kw, q_rest, KN, alpha = joint_gains(gains)
    n, Jp = q.shape[0], w.Jp
    v = w.u
    for i in range(n):
        xi1 = -alpha * Kw[i] * (q[i] - q_rest[i])
        v[i] = qd[i] - xi1
    null_v = null_project_into(Jp, w.J, v, w.y, w.z)
    xi2 = matvec_into(Jp_dot, matvec_into(w.J, v, w.y2), w.v)
    for i in range(n):  # eq. (35)
        xi2[i] = xi2[i] - alpha * Kw[i] * qd[i] - KN[i] * null_v[i]
    acceleration_reference_into(w.p, w.twist, w.quat, target, gains, w.xr, w.e_o)
    null = null_project_into(Jp, w.J, xi2, w.y, w.z)
    qdd_r = matvec_into(Jp, task_error(w), w.v)
    for i in range(n):  # eq. (34)
        qdd_r[i] += null[i]
    return qdd_r


# -- a law on one pinocchio pass: the per-step entry of each controller (one compiled call) ---------------------
@njit(**_INLINE)
def checked(tau):
    """tau, or FloatingPointError if any entry is NaN or inf (the runner reports it and stops the run)."""
    s = 0.0
    for v in tau:
        s += v
    if not np.isfinite(s):  # a NaN or inf anywhere makes the sum non-finite
        raise FloatingPointError("non-finite torque")
    return tau


SHARED_PASS = (4, 5, 6, 7, 8)  # the laws that law_on_pass computes (Controller.command); 1-3 have their own


@njit(**_INLINE)
def terms_into(w, M_upper, nle, J_world, dJ_world, R_joint, p_joint, R_frame, p_frame, qd):
    """The pass's terms (hand_terms_into) into the workspace w."""
    hand_terms_into(M_upper, nle, J_world, dJ_world, R_joint, p_joint, R_frame, p_frame, qd, w.M, w.h, w.J6, w.dJdq6,
                    w.p, w.quat, w.twist, w.R, w.acc)


@njit(**_OPT)
def law_on_pass_in(buf, number, M_upper, nle, J_world, dJ_world, R_joint, p_joint, R_frame, p_frame, target, m,
                   gains, q, qd):
    """tau of controller `number` (SHARED_PASS) from the model's pass (ControllerModel.raw), in the workspace buf
    (control.work): a view of it, checked for NaN/inf; ValueError for a number it does not compute."""
    w = work(buf, q.shape[0], m)
    terms_into(w, M_upper, nle, J_world, dJ_world, R_joint, p_joint, R_frame, p_frame, qd)
    if number == 4:
        tau = simplified_acceleration_m(w, target, gains, q, qd)
    elif number == 5:
        tau = simplified_acceleration(w, target, gains, q, qd)
    elif number == 6:
        tau = gauss(w, target, gains, q, qd)
    elif number == 7:
        tau = dynamical_decoupling(w, target, gains, q, qd)
    elif number == 8:
        tau = dynamical_decoupling_m(w, target, gains, q, qd)
    else:
        raise ValueError("law_on_pass computes the controllers 4-8 only")
    return checked(tau)


def law_on_pass(number, M_upper, nle, J_world, dJ_world, R_joint, p_joint, R_frame, p_frame, target, m, gains, q,
                qd):
    """law_on_pass_in on a fresh workspace, its torque copied out (Controller.command; Python holds the workspace
    while the compiled call reads its views)."""
    buf = np.empty(work_size(q.shape[0]))
    return law_on_pass_in(buf, number, M_upper, nle, J_world, dJ_world, R_joint, p_joint, R_frame, p_frame, target,
                          m, gains, q, qd).copy()


@njit(**_OPT)
def integrated_reference_in(buf, J_world, R_joint, p_joint, R_frame, p_frame, target, m, gains, q, dt, q_r, mem,
                            conf):
    """Controller 1's reference in the workspace buf: q_r-dot of eq. (11), q_r-ddot of eq. (12)
    (derivative_step_into) and the integration of eq. (13), q_r += q_r-dot dt, in place. Returns (q_r-dot,
    q_r-ddot), views of buf."""
    n = q.shape[0]
    w = work(buf, n, m)
    hand_kinematics_into(J_world, R_joint, p_joint, R_frame, p_frame, w.J6, w.p, w.R, w.quat)
    qd_r = velocity_reference_joint_into(w, target, gains, q, w.v)
    qdd_r = derivative_step_into(qd_r, dt, mem, conf, w.d[:n], w.dd[:n])
    for i in range(q_r.shape[0]):
        q_r[i] += qd_r[i] * dt
    return qd_r, qdd_r


def integrated_reference(J_world, R_joint, p_joint, R_frame, p_frame, target, m, gains, q, dt, q_r, mem, conf):
    """integrated_reference_in on a fresh workspace, (q_r-dot, q_r-ddot) copied out (VelocityIntegrated.command)."""
    buf = np.empty(work_size(q.shape[0]))
    qd_r, qdd_r = integrated_reference_in(buf, J_world, R_joint, p_joint, R_frame, p_frame, target, m, gains, q, dt,
                                          q_r, mem, conf)
    return qd_r.copy(), qdd_r.copy()


@njit(**_INLINE)
def joint_pd_into(tau_id, q_r, qd_r, q, qd, gains, tau):
    """Controller 1's torque into tau (n,), eq. (14): the inverse dynamics at the reference,
    tau_id = M(q_r) q_r-ddot + C + g, plus K_qd (q_r-dot - q-dot) + K_qp (q_r - q); checked for NaN/inf."""
    Kqp, Kqd, _, _, _, _ = joint_gains(gains)
    for i in range(q.shape[0]):
        tau[i] = tau_id[i] + Kqd[i] * (qd_r[i] - qd[i]) + Kqp[i] * (q_r[i] - q[i])
    return checked(tau)


@njit(**_OPT)
def joint_pd(tau_id, q_r, qd_r, q, qd, gains):
    """Eq. (14) (joint_pd_into on a fresh array)."""
    return joint_pd_into(tau_id, q_r, qd_r, q, qd, gains, np.empty(q.shape[0]))


@njit(**_OPT)
def velocity_on_pass_in(buf, M_upper, nle, J_world, dJ_world, R_joint, p_joint, R_frame, p_frame, target, m, gains,
                        q, qd, dt, mem, conf):
    """Controller 2, eq. (23), in the workspace buf: tau = M q_r-ddot + C + g + K_qd (q_r-dot - q-dot), q_r-dot of
    eq. (11) and q_r-ddot its numerical derivative (eq. (12), derivative_step_into); checked for NaN/inf."""
    n = q.shape[0]
    w = work(buf, n, m)
    terms_into(w, M_upper, nle, J_world, dJ_world, R_joint, p_joint, R_frame, p_frame, qd)
    _, Kqd, _, _, _, _ = joint_gains(gains)
    qd_r = velocity_reference_joint_into(w, target, gains, q, w.v)
    qdd_r = derivative_step_into(qd_r, dt, mem, conf, w.d[:n], w.dd[:n])
    tau = matvec_into(w.M, qdd_r, w.tau)
    for i in range(n):
        tau[i] += w.h[i]
    for i in range(n):
        tau[i] += Kqd[i] * (qd_r[i] - qd[i])
    return checked(tau)


def velocity_on_pass(M_upper, nle, J_world, dJ_world, R_joint, p_joint, R_frame, p_frame, target, m, gains, q, qd,
                     dt, mem, conf):
    """velocity_on_pass_in on a fresh workspace, its torque copied out (Velocity.command)."""
    buf = np.empty(work_size(q.shape[0]))
    return velocity_on_pass_in(buf, M_upper, nle, J_world, dJ_world, R_joint, p_joint, R_frame, p_frame, target, m,
                               gains, q, qd, dt, mem, conf).copy()


@njit(**_OPT)
def hsu_on_pass_in(buf, M_upper, nle, J_world, dJ_world, R_joint, p_joint, R_frame, p_frame, target, m, gains, q, qd,
                   dt, mem, conf):
    """Controller 3, eq. (32), in the workspace buf: tau = M q_r-ddot + C + g, q_r-ddot of eqs. (34)-(35)
    (hsu_acceleration), with J^+-dot the numerical derivative of J^+ (derivative_step_into over its n m
    entries); checked for NaN/inf."""
    n = q.shape[0]
    w = work(buf, n, m)
    terms_into(w, M_upper, nle, J_world, dJ_world, R_joint, p_joint, R_frame, p_frame, qd)
    Jp = pinv_into(w.J, w.JJt, w.X, w.Jp)
    Jp_dot = derivative_step_into(Jp.ravel(), dt, mem, conf, w.d, w.dd).reshape(Jp.shape)
    qdd_r = hsu_acceleration(w, target, gains, q, qd, Jp_dot)
    tau = matvec_into(w.M, qdd_r, w.tau)
    for i in range(n):
        tau[i] += w.h[i]
    return checked(tau)


def hsu_on_pass(M_upper, nle, J_world, dJ_world, R_joint, p_joint, R_frame, p_frame, target, m, gains, q, qd, dt,
                mem, conf):
    """hsu_on_pass_in on a fresh workspace, its torque copied out (Hsu.command)."""
    buf = np.empty(work_size(q.shape[0]))
    return hsu_on_pass_in(buf, M_upper, nle, J_world, dJ_world, R_joint, p_joint, R_frame, p_frame, target, m, gains,
                          q, qd, dt, mem, conf).copy()


# numba's cache follows the sources the laws compile in (model.compiled)
refresh(__name__, *(f"opspace_lab.{m}" for m in ("control.linalg", "control.work", "model.dynamics", "model.filters",
                                                  "model.packed", "model.spatial")))
