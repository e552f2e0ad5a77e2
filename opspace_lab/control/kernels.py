"""The laws' per-step arithmetic, compiled (numba): one function per equation block, on fixed small sizes
(n = 7 joints, m = 3 or 6 task dimensions), with the paper's equation numbers.

Why compiled: each numpy call on a 3x3 to 7x7 array costs about a microsecond of Python overhead, which is more
than its arithmetic; a law is a few dozen of them. Here a law is one call (bench --perf: the step's cost against
a bare mj_step). The numpy versions these replace are kept as the tests' reference (tests/test_kernels.py).

Packed arguments (built once, outside the step):
    gains  (5 * 3 + 5 * n + 1,): Kp, Kd, Ko, Ka (3 each), then a spare 3, Kqp, Kqd, Kw, q_rest, KN (n each), alpha
    target (19,): Target.vector(): p_d, p_d-dot, p_d-ddot, alpha_d (w x y z; zeros for a position task),
                  omega_d, omega_d-dot
Solves use LU with partial pivoting (as LAPACK's gesv does), so an indefinite model M (an inconsistent identified
set, Appendix B) is solved as before, not refused; a singular one raises LinAlgError.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..model.dynamics import hand_kinematics, hand_terms
from ..model.filters import derivative_step

_OPT = dict(cache=True, nogil=True)


def gain_vector(gains) -> np.ndarray:
    """Pack a Gains for the kernels (see the module docstring)."""
    return np.concatenate((gains.Kp, gains.Kd, gains.Ko, gains.Ka, np.zeros(3), gains.Kqp, gains.Kqd, gains.Kw,
                           gains.q_rest, gains.KN, [gains.alpha]))


# -- linear algebra on small matrices ----------------------------------------------------------------------------
@njit(**_OPT)
def lu_solve(A, B):
    """X with A X = B, A (k, k), B (k, r): Gaussian elimination with partial pivoting."""
    k, r = A.shape[0], B.shape[1]
    a = A.copy()
    x = B.copy()
    for j in range(k):
        p = j
        for i in range(j + 1, k):
            if abs(a[i, j]) > abs(a[p, j]):
                p = i
        if a[p, j] == 0.0:
            raise np.linalg.LinAlgError("Singular matrix")
        if p != j:
            for c in range(k):
                a[j, c], a[p, c] = a[p, c], a[j, c]
            for c in range(r):
                x[j, c], x[p, c] = x[p, c], x[j, c]
        for i in range(j + 1, k):
            f = a[i, j] / a[j, j]
            for c in range(j + 1, k):
                a[i, c] -= f * a[j, c]
            for c in range(r):
                x[i, c] -= f * x[j, c]
    for j in range(k - 1, -1, -1):
        for c in range(r):
            s = x[j, c]
            for i in range(j + 1, k):
                s -= a[j, i] * x[i, c]
            x[j, c] = s / a[j, j]
    return x


@njit(**_OPT)
def matvec(A, x):
    out = np.zeros(A.shape[0])
    for i in range(A.shape[0]):
        s = 0.0
        for j in range(A.shape[1]):
            s += A[i, j] * x[j]
        out[i] = s
    return out


@njit(**_OPT)
def matvec_t(A, x):
    """A^T x."""
    out = np.zeros(A.shape[1])
    for j in range(A.shape[1]):
        s = 0.0
        for i in range(A.shape[0]):
            s += A[i, j] * x[i]
        out[j] = s
    return out


@njit(**_OPT)
def pinv(J):
    """J^+ = J^T (J J^T)^-1 of a full-row-rank J (m, n), Section 2: (n, m)."""
    m, n = J.shape
    JJt = np.zeros((m, m))
    for i in range(m):
        for j in range(m):
            s = 0.0
            for c in range(n):
                s += J[i, c] * J[j, c]
            JJt[i, j] = s
    return lu_solve(JJt, J.copy()).T.copy()


@njit(**_OPT)
def inertia_weighted_pinv(J, M):
    """J-bar = M^-1 J^T (J M^-1 J^T)^-1 and M-bar = (J M^-1 J^T)^-1, eq. (50): (n, m), (m, m)."""
    m, n = J.shape
    MinvJt = lu_solve(M, J.T.copy())  # (n, m)
    JMJ = np.zeros((m, m))
    for i in range(m):
        for j in range(m):
            s = 0.0
            for c in range(n):
                s += J[i, c] * MinvJt[c, j]
            JMJ[i, j] = s
    Mbar = lu_solve(JMJ, np.eye(m))
    Jbar = np.zeros((n, m))
    for i in range(n):
        for j in range(m):
            s = 0.0
            for c in range(m):
                s += MinvJt[i, c] * Mbar[c, j]
            Jbar[i, j] = s
    return Jbar, Mbar


@njit(**_OPT)
def null_project(Jp, J, x):
    """(I - J^+ J) x: the part of x in the null space of J (eqs. (11), (34), (43))."""
    return x - matvec(Jp, matvec(J, x))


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
    """x_r-ddot of eq. (26), with orientation eqs. (77)-(79): (m,)."""
    xr = np.empty(m)
    for i in range(3):  # eq. (77)
        xr[i] = target[6 + i] + gains[3 + i] * (target[3 + i] - twist[i]) + gains[i] * (target[i] - p[i])
    if m == 6:
        e_o = orientation_error(target[9:13], quat)
        for i in range(3):  # eq. (78)
            xr[3 + i] = target[16 + i] + gains[9 + i] * (target[13 + i] - twist[3 + i]) - gains[6 + i] * e_o[i]
    return xr


@njit(**_OPT)
def velocity_reference(p, quat, target, gains, m):
    """x_r-dot of eq. (10), with orientation eqs. (74)-(76): [p_d' + Kp (p_d - p); omega_d - Ko e_o] (m,)."""
    xr = np.empty(m)
    for i in range(3):  # eq. (74)
        xr[i] = target[3 + i] + gains[i] * (target[i] - p[i])
    if m == 6:
        e_o = orientation_error(target[9:13], quat)
        for i in range(3):  # eq. (75)
            xr[3 + i] = target[13 + i] - gains[6 + i] * e_o[i]
    return xr


@njit(**_OPT)
def null_command(q, qd, gains, n):
    """-K_qd q-dot - alpha grad g, grad g = K_w (q - q_rest) of eq. (9): the null-space term of eqs. (40), (46),
    (55), (60), (66)."""
    Kqd, Kw, q_rest, alpha = gains[15 + n:15 + 2 * n], gains[15 + 2 * n:15 + 3 * n], gains[15 + 3 * n:15 + 4 * n], \
        gains[15 + 5 * n]
    out = np.empty(n)
    for i in range(n):
        out[i] = -Kqd[i] * qd[i] - alpha * Kw[i] * (q[i] - q_rest[i])
    return out


# -- the laws ------------------------------------------------------------------------------------------------------
@njit(**_OPT)
def simplified_acceleration_m(M, h, J, dJdq, p, twist, quat, target, gains, q, qd):
    """Controller 4, eqs. (38)-(40): tau = M (J^+ (x_r-ddot - J-dot q-dot) + (I - J^+ J) xi_2) + C + g."""
    n, m = J.shape[1], J.shape[0]
    Jp = pinv(J)
    xi2 = null_command(q, qd, gains, n)  # eq. (40)
    qdd_r = matvec(Jp, acceleration_reference(p, twist, quat, target, gains, m) - dJdq) + null_project(Jp, J, xi2)
    return matvec(M, qdd_r) + h  # eq. (38)


@njit(**_OPT)
def simplified_acceleration(M, h, J, dJdq, p, twist, quat, target, gains, q, qd):
    """Controller 5, eqs. (43)-(46): tau = M J^+ (x_r-ddot - J-dot q-dot) + C + g + (I - J^+ J) xi_2."""
    n, m = J.shape[1], J.shape[0]
    Jp = pinv(J)
    qdd_r = matvec(Jp, acceleration_reference(p, twist, quat, target, gains, m) - dJdq)  # eq. (45)
    xi2 = null_command(q, qd, gains, n)  # eq. (46)
    return matvec(M, qdd_r) + h + null_project(Jp, J, xi2)  # eq. (43)


@njit(**_OPT)
def gauss(M, h, J, dJdq, p, twist, quat, target, gains, q, qd):
    """Controller 6, eqs. (50)-(56): tau = J^T F + (I - J^T J-bar^T) tau_null,
    F = M-bar (x_r-ddot - J-dot q-dot) + J-bar^T (C + g)."""
    n, m = J.shape[1], J.shape[0]
    Jbar, Mbar = inertia_weighted_pinv(J, M)
    F = matvec(Mbar, acceleration_reference(p, twist, quat, target, gains, m) - dJdq) + matvec_t(Jbar, h)
    tau_null = null_command(q, qd, gains, n)
    return matvec_t(J, F) + tau_null - matvec_t(J, matvec_t(Jbar, tau_null))  # eq. (55)


@njit(**_OPT)
def dynamical_decoupling(M, h, J, dJdq, p, twist, quat, target, gains, q, qd):
    """Controller 7, eqs. (58)-(60): tau = C + g + J^T M-bar (x_r-ddot - J-dot q-dot) + (I - J^T J-bar^T) tau_null."""
    n, m = J.shape[1], J.shape[0]
    Jbar, Mbar = inertia_weighted_pinv(J, M)
    F = matvec(Mbar, acceleration_reference(p, twist, quat, target, gains, m) - dJdq)  # eq. (59)
    tau_null = null_command(q, qd, gains, n)  # eq. (60)
    return h + matvec_t(J, F) + tau_null - matvec_t(J, matvec_t(Jbar, tau_null))  # eq. (58)


@njit(**_OPT)
def dynamical_decoupling_m(M, h, J, dJdq, p, twist, quat, target, gains, q, qd):
    """Controller 8, eqs. (63)-(66): tau = M (J-bar (x_r-ddot - J-dot q-dot) + (I - J-bar J) q0-ddot) + C + g."""
    n, m = J.shape[1], J.shape[0]
    Jbar, _ = inertia_weighted_pinv(J, M)
    qdd_0 = null_command(q, qd, gains, n)  # eq. (66)
    qdd = matvec(Jbar, acceleration_reference(p, twist, quat, target, gains, m) - dJdq) + null_project(Jbar, J, qdd_0)
    return matvec(M, qdd) + h  # eq. (64)


@njit(**_OPT)
def velocity_reference_joint(J, p, quat, target, gains, q):
    """q_r-dot of eq. (11): J^+ x_r-dot - alpha (I - J^+ J) grad g."""
    n, m = J.shape[1], J.shape[0]
    Jp = pinv(J)
    Kw, q_rest, alpha = gains[15 + 2 * n:15 + 3 * n], gains[15 + 3 * n:15 + 4 * n], gains[15 + 5 * n]
    grad = Kw * (q - q_rest)
    return matvec(Jp, velocity_reference(p, quat, target, gains, m)) - alpha * null_project(Jp, J, grad)


@njit(**_OPT)
def hsu_acceleration(J, dJdq, p, twist, quat, target, gains, q, qd, Jp, Jp_dot):
    """Controller 3's q_r-ddot, eqs. (34)-(35), with xi_1 = -alpha grad g and xi_1-dot = -alpha K_w q-dot:
    q_r-ddot = J^+ (x_r-ddot - J-dot q-dot) + (I - J^+ J) xi_2,
    xi_2 = J^+-dot J (q-dot - xi_1) + xi_1-dot - K_N (I - J^+ J)(q-dot - xi_1)."""
    n, m = J.shape[1], J.shape[0]
    Kw, q_rest, KN, alpha = gains[15 + 2 * n:15 + 3 * n], gains[15 + 3 * n:15 + 4 * n], \
        gains[15 + 4 * n:15 + 5 * n], gains[15 + 5 * n]
    xi1 = -alpha * Kw * (q - q_rest)
    v = qd - xi1
    xi2 = matvec(Jp_dot, matvec(J, v)) - alpha * Kw * qd - KN * null_project(Jp, J, v)  # eq. (35)
    xr = acceleration_reference(p, twist, quat, target, gains, m)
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


@njit(**_OPT)
def law_on_pass(number, M_upper, nle, J_world, dJ_world, R_joint, p_joint, R_frame, p_frame, target, m, gains, q,
                qd):
    """tau of controller `number` (4-8), from the model's pass (ControllerModel.raw) unpacked by hand_terms."""
    M, h, J6, dJdq6, p, quat, twist = hand_terms(M_upper, nle, J_world, dJ_world, R_joint, p_joint, R_frame,
                                                 p_frame, qd)
    J, dJdq = J6[:m], dJdq6[:m]
    if number == 4:
        return checked(simplified_acceleration_m(M, h, J, dJdq, p, twist, quat, target, gains, q, qd))
    if number == 5:
        return checked(simplified_acceleration(M, h, J, dJdq, p, twist, quat, target, gains, q, qd))
    if number == 6:
        return checked(gauss(M, h, J, dJdq, p, twist, quat, target, gains, q, qd))
    if number == 7:
        return dynamical_decoupling(M, h, J, dJdq, p, twist, quat, target, gains, q, qd)
    return checked(dynamical_decoupling_m(M, h, J, dJdq, p, twist, quat, target, gains, q, qd))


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
    """Eq. (14)'s servo on top of the inverse dynamics at the reference: + K_qd (q_r-dot - q-dot) + K_qp (q_r - q)."""
    n = q.shape[0]
    out = np.empty(n)
    for i in range(n):
        out[i] = tau_id[i] + gains[15 + n + i] * (qd_r[i] - qd[i]) + gains[15 + i] * (q_r[i] - q[i])
    return checked(out)


@njit(**_OPT)
def velocity_on_pass(M_upper, nle, J_world, dJ_world, R_joint, p_joint, R_frame, p_frame, target, m, gains, q, qd,
                     dt, mem, conf):
    """Controller 2, eq. (23): tau = M q_r-ddot + C + g + K_qd (q_r-dot - q-dot), q_r-dot of eq. (11) and q_r-ddot
    its numerical derivative (eq. (12), derivative_step)."""
    n = q.shape[0]
    M, h, J6, _, p, quat, _ = hand_terms(M_upper, nle, J_world, dJ_world, R_joint, p_joint, R_frame, p_frame, qd)
    qd_r = velocity_reference_joint(J6[:m], p, quat, target, gains, q)
    qdd_r = derivative_step(qd_r, dt, mem, conf)
    tau = matvec(M, qdd_r) + h
    for i in range(n):
        tau[i] += gains[15 + n + i] * (qd_r[i] - qd[i])
    return checked(tau)


@njit(**_OPT)
def hsu_on_pass(M_upper, nle, J_world, dJ_world, R_joint, p_joint, R_frame, p_frame, target, m, gains, q, qd, dt,
                mem, conf):
    """Controller 3, eq. (32): tau = M q_r-ddot + C + g, q_r-ddot of eqs. (34)-(35) (hsu_acceleration), with J^+-dot
    the numerical derivative of J^+ (derivative_step over its n m entries)."""
    M, h, J6, dJdq6, p, quat, twist = hand_terms(M_upper, nle, J_world, dJ_world, R_joint, p_joint, R_frame,
                                                 p_frame, qd)
    J, dJdq = J6[:m], dJdq6[:m]
    Jp = pinv(J)
    Jp_dot = derivative_step(Jp.ravel(), dt, mem, conf).reshape(Jp.shape)
    qdd_r = hsu_acceleration(J, dJdq, p, twist, quat, target, gains, q, qd, Jp, Jp_dot)
    return checked(matvec(M, qdd_r) + h)
