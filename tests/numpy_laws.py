"""The laws' readable numpy forms, written from the paper's equations, beside which the compiled kernels
(control.kernels, control.linalg) are checked (tests/test_kernels.py, tests/test_controllers.py).

Where the paper gives a law in two forms, the form here is the other one than the kernel's (e.g. eq. (42) for
controller 4, whose kernel computes eqs. (38)-(39); M J-bar for J^T M-bar in eqs. (56) and (58)), so an
agreement checks the algebra as well as the arithmetic. t is a RigidBodyTerms (model.dynamics), g a Gains."""

import numpy as np

from opspace_lab.model.spatial import orientation_error


def pinv(J):
    """J^+ = J^T (J J^T)^-1 of a full-row-rank J (Section 2), by a solve."""
    return np.linalg.solve(J @ J.T, J).T  # (n, m)


def inertia_weighted_pinv(J, M):
    """J-bar = M^-1 J^T (J M^-1 J^T)^-1 and M-bar = (J M^-1 J^T)^-1, eq. (50)."""
    MinvJt = np.linalg.solve(M, J.T)  # (n, m)
    Mbar = np.linalg.inv(J @ MinvJt)  # (m, m)
    return MinvJt @ Mbar, Mbar


def grad_cost(q, g):
    """Gradient of the null-space cost eq. (9): grad g = K_w (q - q_rest)."""
    return g.Kw * (q - g.q_rest)


def null_space(Jp, J):
    """I - J^+ J (n, n): the projector onto the null space of J (Section 2)."""
    return np.eye(J.shape[1]) - Jp @ J


def velocity_reference(t, target, g):
    """x_r-dot of eq. (10), with orientation eqs. (74)-(76)."""
    pd_r = target.v + g.Kp * (target.p - t.p)  # eq. (74)
    if target.quat is None:
        return pd_r
    omega_r = target.omega - g.Ko * orientation_error(target.quat, t.quat)  # eq. (75)
    return np.concatenate((pd_r, omega_r))  # eq. (76)


def acceleration_reference(t, target, g):
    """x_r-ddot of eq. (26), with orientation eqs. (77)-(79) (K_d on e-dot: eqs. (44)-(46), (54) print K_p)."""
    pdd_r = target.a + g.Kd * (target.v - t.twist[:3]) + g.Kp * (target.p - t.p)  # eq. (77)
    if target.quat is None:
        return pdd_r
    e_o = orientation_error(target.quat, t.quat)
    omegad_r = target.omegadot + g.Ka * (target.omega - t.twist[3:]) - g.Ko * e_o  # eq. (78)
    return np.concatenate((pdd_r, omegad_r))  # eq. (79)


def null_command(q, qd, g):
    """-K_qd q-dot - alpha grad g: xi_2 of eqs. (40), (46), tau_null of (60), q0-ddot of (66)."""
    return -g.Kqd * qd - g.alpha * grad_cost(q, g)


def law4(t, target, g, q, qd):
    """Controller 4 by eq. (42): M J^+ (x_r-ddot - J-dot q-dot) + C + g + M (I - J^+ J) xi_2."""
    J, m = t.J[:target.m], target.m
    Jp = pinv(J)
    u = acceleration_reference(t, target, g) - t.dJdq[:m]
    return t.M @ Jp @ u + t.h + t.M @ null_space(Jp, J) @ null_command(q, qd, g)


def law5(t, target, g, q, qd):
    """Controller 5 by eq. (44): M J^+ (x_r-ddot - J-dot q-dot) + C + g + (I - J^+ J)(-K_qd q-dot - alpha grad g)."""
    J, m = t.J[:target.m], target.m
    Jp = pinv(J)
    u = acceleration_reference(t, target, g) - t.dJdq[:m]
    return t.M @ Jp @ u + t.h + null_space(Jp, J) @ null_command(q, qd, g)


def law6(t, target, g, q, qd):
    """Controller 6 by eq. (56): M J-bar (x_r-ddot - J-dot q-dot + J M^-1 (C + g)) + (I - J^T J-bar^T) tau_null."""
    J, m = t.J[:target.m], target.m
    Jbar, _ = inertia_weighted_pinv(J, t.M)
    u = acceleration_reference(t, target, g) - t.dJdq[:m] + J @ np.linalg.solve(t.M, t.h)
    return t.M @ Jbar @ u + (np.eye(J.shape[1]) - J.T @ Jbar.T) @ null_command(q, qd, g)


def law7(t, target, g, q, qd):
    """Controller 7 by eq. (58), second line: M J-bar (x_r-ddot - J-dot q-dot) + C + g + (I - J^T J-bar^T) tau_null,
    tau_null of eq. (60)."""
    J, m = t.J[:target.m], target.m
    Jbar, _ = inertia_weighted_pinv(J, t.M)
    u = acceleration_reference(t, target, g) - t.dJdq[:m]
    return t.M @ Jbar @ u + t.h + (np.eye(J.shape[1]) - J.T @ Jbar.T) @ null_command(q, qd, g)


def law8(t, target, g, q, qd):
    """Controller 8 by eq. (64), first line: C + g + J^T F + (I - J^T J-bar^T) M q0-ddot, F of eq. (65), q0-ddot of
    eq. (66)."""
    J, m = t.J[:target.m], target.m
    Jbar, Mbar = inertia_weighted_pinv(J, t.M)
    F = Mbar @ (acceleration_reference(t, target, g) - t.dJdq[:m])  # eq. (65)
    return t.h + J.T @ F + (np.eye(J.shape[1]) - J.T @ Jbar.T) @ t.M @ null_command(q, qd, g)


SHARED_PASS_LAWS = {4: law4, 5: law5, 6: law6, 7: law7, 8: law8}


def joint_velocity_reference(t, target, g, q):
    """q_r-dot of eq. (11): J^+ x_r-dot + (I - J^+ J) xi_1, xi_1 = -alpha grad g."""
    J = t.J[:target.m]
    Jp = pinv(J)
    return Jp @ velocity_reference(t, target, g) - g.alpha * null_space(Jp, J) @ grad_cost(q, g)


def hsu_acceleration(t, target, g, q, qd, Jp_dot):
    """Controller 3's q_r-ddot, eqs. (34)-(35) with xi_1 = -alpha grad g, xi_1-dot = -alpha K_w q-dot."""
    J, m = t.J[:target.m], target.m
    Jp = pinv(J)
    N = null_space(Jp, J)
    xi1 = -g.alpha * grad_cost(q, g)
    xi2 = Jp_dot @ J @ (qd - xi1) - g.alpha * g.Kw * qd - g.KN * (N @ (qd - xi1))  # eq. (35)
    return Jp @ (acceleration_reference(t, target, g) - t.dJdq[:m]) + N @ xi2  # eq. (34)


def joint_pd(tau_id, q_r, qd_r, q, qd, g):
    """Eq. (14) on the inverse dynamics at the reference: tau_id + K_qd (q_r-dot - q-dot) + K_qp (q_r - q)."""
    return tau_id + g.Kqd * (qd_r - qd) + g.Kqp * (q_r - q)
