"""The laws' per-step arithmetic, compiled (numba): one function per equation block, on fixed small sizes
(n = 7 joints, m = 3 or 6 task dimensions), with the paper's equation numbers.

Why compiled: each numpy call on a 3x3 to 7x7 array costs about a microsecond of Python overhead, which is more
than its arithmetic; a law is a few dozen of them. Here a law is one call (bench --perf: the step's cost against
a bare mj_step). Each kernel's readable numpy form, written from the paper's equations, is in tests/numpy_laws.py;
tests/test_kernels.py checks that they agree on random states.

The packed arguments (built once, outside the step) are read by name, never by offset:
    gains  (13 + 5 n,): gain_vector's layout; task_gains gives Kp, Kd, Ko, Ka (3,), joint_gains gives Kqp, Kqd, Kw,
           q_rest, KN (n,) and alpha
    target (19,): Target.vector(), read through target.P_D, V_D, A_D, QUAT_D, OMEGA_D, OMEGADOT_D
Every law's torque passes `checked` (NaN or inf raise FloatingPointError) before it leaves its kernel.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..model.dynamics import hand_kinematics, hand_terms
from ..model.filters import derivative_step
from .linalg import inertia_weighted_pinv, matvec, matvec_t, null_project, pinv
from .target import A_D, OMEGA_D, OMEGADOT_D, P_D, QUAT_D, V_D

_OPT = dict(cache=True, nogil=True)

# -- the packed gains --------------------------------------------------------------------------------------------
TASK_GAINS = ("Kp", "Kd", "Ko", "Ka")  # (3,) each, first
JOINT_GAINS = ("Kqp", "Kqd", "Kw", "q_rest", "KN")  # (n,) each, after alpha
KP, KD, KO, KA = slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12)
ALPHA = 12  # alpha, the step on the cost gradient of eq. (9)
JOINT = 13  # where the joint gains begin


def gain_vector(gains) -> np.ndarray:
    """Pack a Gains for the kernels: Kp, Kd, Ko, Ka, alpha, Kqp, Kqd, Kw, q_rest, KN (the layout above)."""
    return np.concatenate([getattr(gains, k) for k in TASK_GAINS] + [[gains.alpha]]
                          + [getattr(gains, k) for k in JOINT_GAINS])


@njit(**_OPT)
def task_gains(gains):
    """Kp, Kd, Ko, Ka (3,) each: views into the packed gains."""
    return gains[KP], gains[KD], gains[KO], gains[KA]


@njit(**_OPT)
def joint_gains(gains):
    """Kqp, Kqd, Kw, q_rest, KN (n,) each, views into the packed gains, and alpha."""
    n = (gains.shape[0] - JOINT) // 5

    def row(k):  # the k-th of JOINT_GAINS
        return gains[JOINT + k * n:JOINT + (k + 1) * n]

    return row(0), row(1), row(2), row(3), row(4), gains[ALPHA]


# -- task-space references (Sections 3 and 4) --------------------------------------------------------------------
@njit(**_OPT)
def orientation_error(quat_d, quat):
    """Eq. (72), with the sign of quat chosen so that eta_d eta + eps_d . eps >= 0 (spatial.orientation_error)."""
    sgn = 1.0
    if quat_d[0] * quat[0] + quat_d[1] * quat[1] + quat_d[2] * quat[2] + quat_d[3] * quat[3] < 0.0:
        sgn = -1.0
    eta_d, eta = quat_d[0], sgn * quat[0]
    ex, ey, ez = sgn * quat[1], sgn * quat[2], sgn * quat[3]
    dx, dy, dz = quat_d[1], quat_d[2], quat_d[3]
    out = np.empty(3)
    out[0] = eta_d * ex - eta * dx + (dy * ez - dz * ey)
    out[1] = eta_d * ey - eta * dy + (dz * ex - dx * ez)
    out[2] = eta_d * ez - eta * dz + (dx * ey - dy * ex)
    return out


@njit(**_OPT)
def acceleration_reference(p, twist, quat, target, gains, m):
    """x_r-ddot of eq. (26), with orientation eqs. (77)-(79): [pdd_r; omegad_r] (m,); twist = [v; omega]."""
    Kp, Kd, Ko, Ka = task_gains(gains)
    p_d, v_d, a_d = target[P_D], target[V_D], target[A_D]
    xr = np.empty(m)
    pdd_r = xr[:3]
    for i in range(3):  # eq. (77)
        pdd_r[i] = a_d[i] + Kd[i] * (v_d[i] - twist[i]) + Kp[i] * (p_d[i] - p[i])
    if m == 6:
        omega_d, omegadot_d, omega = target[OMEGA_D], target[OMEGADOT_D], twist[3:]
        e_o = orientation_error(target[QUAT_D], quat)
        omegad_r = xr[3:]
        for i in range(3):  # eq. (78)
            omegad_r[i] = omegadot_d[i] + Ka[i] * (omega_d[i] - omega[i]) - Ko[i] * e_o[i]
    return xr


@njit(**_OPT)
def velocity_reference(p, quat, target, gains, m):
    """x_r-dot of eq. (10), with orientation eqs. (74)-(76): [p_d' + Kp (p_d - p); omega_d - Ko e_o] (m,)."""
    Kp, _, Ko, _ = task_gains(gains)
    p_d, v_d = target[P_D], target[V_D]
    xr = np.empty(m)
    pd_r = xr[:3]
    for i in range(3):  # eq. (74)
        pd_r[i] = v_d[i] + Kp[i] * (p_d[i] - p[i])
    if m == 6:
        omega_d = target[OMEGA_D]
        e_o = orientation_error(target[QUAT_D], quat)
        omega_r = xr[3:]
        for i in range(3):  # eq. (75)
            omega_r[i] = omega_d[i] - Ko[i] * e_o[i]
    return xr


@njit(**_OPT)
def null_command(q, qd, gains):
    """-K_qd q-dot - alpha grad g, grad g = K_w (q - q_rest) of eq. (9): the null-space term of eqs. (40), (46),
    (55), (60), (66) (xi_2, tau_null, q0-ddot)."""
    _, Kqd, Kw, q_rest, _, alpha = joint_gains(gains)
    out = np.empty(q.shape[0])
    for i in range(q.shape[0]):
        out[i] = -Kqd[i] * qd[i] - alpha * Kw[i] * (q[i] - q_rest[i])
    return out


# -- the laws 4-8 ------------------------------------------------------------------------------------------------
@njit(**_OPT)
def simplified_acceleration_m(M, h, J, dJdq, p, twist, quat, target, gains, q, qd):
    """Controller 4, eqs. (38)-(40): tau = M (J^+ (x_r-ddot - J-dot q-dot) + (I - J^+ J) xi_2) + C + g."""
    Jp = pinv(J)
    xi2 = null_command(q, qd, gains)  # eq. (40)
    xr = acceleration_reference(p, twist, quat, target, gains, J.shape[0])
    qdd_r = matvec(Jp, xr - dJdq) + null_project(Jp, J, xi2)  # eq. (39)
    return matvec(M, qdd_r) + h  # eq. (38)


@njit(**_OPT)
def simplified_acceleration(M, h, J, dJdq, p, twist, quat, target, gains, q, qd):
    """Controller 5, eqs. (43)-(46): tau = M J^+ (x_r-ddot - J-dot q-dot) + C + g + (I - J^+ J) xi_2."""
    Jp = pinv(J)
    xr = acceleration_reference(p, twist, quat, target, gains, J.shape[0])
    qdd_r = matvec(Jp, xr - dJdq)  # eq. (45)
    xi2 = null_command(q, qd, gains)  # eq. (46)
    return matvec(M, qdd_r) + h + null_project(Jp, J, xi2)  # eq. (43)


@njit(**_OPT)
def gauss(M, h, J, dJdq, p, twist, quat, target, gains, q, qd):
    """Controller 6, eqs. (50)-(56): tau = J^T F + (I - J^T J-bar^T) tau_null,
    F = M-bar (x_r-ddot - J-dot q-dot) + J-bar^T (C + g)."""
    Jbar, Mbar = inertia_weighted_pinv(J, M)  # eq. (50)
    xr = acceleration_reference(p, twist, quat, target, gains, J.shape[0])
    F = matvec(Mbar, xr - dJdq) + matvec_t(Jbar, h)  # eqs. (51)-(53)
    tau_null = null_command(q, qd, gains)
    return matvec_t(J, F) + tau_null - matvec_t(J, matvec_t(Jbar, tau_null))  # eq. (55)


@njit(**_OPT)
def dynamical_decoupling(M, h, J, dJdq, p, twist, quat, target, gains, q, qd):
    """Controller 7, eqs. (58)-(60): tau = C + g + J^T M-bar (x_r-ddot - J-dot q-dot) + (I - J^T J-bar^T) tau_null."""
    Jbar, Mbar = inertia_weighted_pinv(J, M)
    xr = acceleration_reference(p, twist, quat, target, gains, J.shape[0])
    F = matvec(Mbar, xr - dJdq)  # eq. (59)
    tau_null = null_command(q, qd, gains)  # eq. (60)
    return h + matvec_t(J, F) + tau_null - matvec_t(J, matvec_t(Jbar, tau_null))  # eq. (58)


@njit(**_OPT)
def dynamical_decoupling_m(M, h, J, dJdq, p, twist, quat, target, gains, q, qd):
    """Controller 8, eqs. (63)-(66): tau = M (J-bar (x_r-ddot - J-dot q-dot) + (I - J-bar J) q0-ddot) + C + g."""
    Jbar, _ = inertia_weighted_pinv(J, M)
    qdd_0 = null_command(q, qd, gains)  # eq. (66)
    xr = acceleration_reference(p, twist, quat, target, gains, J.shape[0])
    qdd = matvec(Jbar, xr - dJdq) + null_project(Jbar, J, qdd_0)
    return matvec(M, qdd) + h  # eq. (64)


# -- the references of the laws 1-3 ------------------------------------------------------------------------------
@njit(**_OPT)
def velocity_reference_joint(J, p, quat, target, gains, q):
    """q_r-dot of eq. (11): J^+ x_r-dot - alpha (I - J^+ J) grad g."""
    Jp = pinv(J)
    _, _, Kw, q_rest, _, alpha = joint_gains(gains)
    grad = Kw * (q - q_rest)  # eq. (9)
    xr = velocity_reference(p, quat, target, gains, J.shape[0])
    return matvec(Jp, xr) - alpha * null_project(Jp, J, grad)


@njit(**_OPT)
def hsu_acceleration(J, dJdq, p, twist, quat, target, gains, q, qd, Jp, Jp_dot):
    """Controller 3's q_r-ddot, eqs. (34)-(35), with xi_1 = -alpha grad g and xi_1-dot = -alpha K_w q-dot:
    q_r-ddot = J^+ (x_r-ddot - J-dot q-dot) + (I - J^+ J) xi_2,
    xi_2 = J^+-dot J (q-dot - xi_1) + xi_1-dot - K_N (I - J^+ J)(q-dot - xi_1)."""
    _, _, Kw, q_rest, KN, alpha = joint_gains(gains)
    xi1 = -alpha * Kw * (q - q_rest)
    v = qd - xi1
    xi2 = matvec(Jp_dot, matvec(J, v)) - alpha * Kw * qd - KN * null_project(Jp, J, v)  # eq. (35)
    xr = acceleration_reference(p, twist, quat, target, gains, J.shape[0])
    return matvec(Jp, xr - dJdq) + null_project(Jp, J, xi2)  # eq. (34)


# -- a law on one pinocchio pass: the per-step entry of each controller (one compiled call) ---------------------
@njit(**_OPT)
def checked(tau):
    """tau, or FloatingPointError if any entry is NaN or inf (the runner reports it and stops the run)."""
    s = 0.0
    for v in tau:
        s += v
    if not np.isfinite(s):  # a NaN or inf anywhere makes the sum non-finite
        raise FloatingPointError("non-finite torque")
    return tau


SHARED_PASS = (4, 5, 6, 7, 8)  # the laws that law_on_pass computes (Controller.command); 1-3 have their own


@njit(**_OPT)
def law_on_pass(number, M_upper, nle, J_world, dJ_world, R_joint, p_joint, R_frame, p_frame, target, m, gains, q,
                qd):
    """tau of controller `number` (SHARED_PASS), from the model's pass (ControllerModel.raw) unpacked by
    hand_terms; checked for NaN/inf; ValueError for a number it does not compute."""
    M, h, J6, dJdq6, p, quat, twist = hand_terms(M_upper, nle, J_world, dJ_world, R_joint, p_joint, R_frame,
                                                 p_frame, qd)
    J, dJdq = J6[:m], dJdq6[:m]
    if number == 4:
        tau = simplified_acceleration_m(M, h, J, dJdq, p, twist, quat, target, gains, q, qd)
    elif number == 5:
        tau = simplified_acceleration(M, h, J, dJdq, p, twist, quat, target, gains, q, qd)
    elif number == 6:
        tau = gauss(M, h, J, dJdq, p, twist, quat, target, gains, q, qd)
    elif number == 7:
        tau = dynamical_decoupling(M, h, J, dJdq, p, twist, quat, target, gains, q, qd)
    elif number == 8:
        tau = dynamical_decoupling_m(M, h, J, dJdq, p, twist, quat, target, gains, q, qd)
    else:
        raise ValueError("law_on_pass computes the controllers 4-8 only")
    return checked(tau)


@njit(**_OPT)
def integrated_reference(J_world, R_joint, p_joint, R_frame, p_frame, target, m, gains, q, dt, q_r, mem, conf):
    """Controller 1's reference: q_r-dot of eq. (11), q_r-ddot of eq. (12) (derivative_step) and the integration
    of eq. (13), q_r += q_r-dot dt, in place. Returns (q_r-dot, q_r-ddot)."""
    J6, p, quat = hand_kinematics(J_world, R_joint, p_joint, R_frame, p_frame)
    qd_r = velocity_reference_joint(J6[:m], p, quat, target, gains, q)
    qdd_r = derivative_step(qd_r, dt, mem, conf)
    for i in range(q_r.shape[0]):
        q_r[i] += qd_r[i] * dt
    return qd_r, qdd_r


@njit(**_OPT)
def joint_pd(tau_id, q_r, qd_r, q, qd, gains):
    """Controller 1's torque, eq. (14): the inverse dynamics at the reference, tau_id = M(q_r) q_r-ddot + C + g,
    plus K_qd (q_r-dot - q-dot) + K_qp (q_r - q); checked for NaN/inf."""
    Kqp, Kqd, _, _, _, _ = joint_gains(gains)
    tau = np.empty(q.shape[0])
    for i in range(q.shape[0]):
        tau[i] = tau_id[i] + Kqd[i] * (qd_r[i] - qd[i]) + Kqp[i] * (q_r[i] - q[i])
    return checked(tau)


@njit(**_OPT)
def velocity_on_pass(M_upper, nle, J_world, dJ_world, R_joint, p_joint, R_frame, p_frame, target, m, gains, q, qd,
                     dt, mem, conf):
    """Controller 2, eq. (23): tau = M q_r-ddot + C + g + K_qd (q_r-dot - q-dot), q_r-dot of eq. (11) and q_r-ddot
    its numerical derivative (eq. (12), derivative_step); checked for NaN/inf."""
    M, h, J6, _, p, quat, _ = hand_terms(M_upper, nle, J_world, dJ_world, R_joint, p_joint, R_frame, p_frame, qd)
    _, Kqd, _, _, _, _ = joint_gains(gains)
    qd_r = velocity_reference_joint(J6[:m], p, quat, target, gains, q)
    qdd_r = derivative_step(qd_r, dt, mem, conf)
    tau = matvec(M, qdd_r) + h
    for i in range(q.shape[0]):
        tau[i] += Kqd[i] * (qd_r[i] - qd[i])
    return checked(tau)


@njit(**_OPT)
def hsu_on_pass(M_upper, nle, J_world, dJ_world, R_joint, p_joint, R_frame, p_frame, target, m, gains, q, qd, dt,
                mem, conf):
    """Controller 3, eq. (32): tau = M q_r-ddot + C + g, q_r-ddot of eqs. (34)-(35) (hsu_acceleration), with J^+-dot
    the numerical derivative of J^+ (derivative_step over its n m entries); checked for NaN/inf."""
    M, h, J6, dJdq6, p, quat, twist = hand_terms(M_upper, nle, J_world, dJ_world, R_joint, p_joint, R_frame,
                                                 p_frame, qd)
    J, dJdq = J6[:m], dJdq6[:m]
    Jp = pinv(J)
    Jp_dot = derivative_step(Jp.ravel(), dt, mem, conf).reshape(Jp.shape)
    qdd_r = hsu_acceleration(J, dJdq, p, twist, quat, target, gains, q, qd, Jp, Jp_dot)
    return checked(matvec(M, qdd_r) + h)
