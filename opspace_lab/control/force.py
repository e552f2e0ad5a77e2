"""Force-based control, Section 3.3: the inertia-weighted pseudo-inverse J-bar = M^-1 J^T (J M^-1 J^T)^-1."""

from __future__ import annotations

from .law import Controller, acceleration_reference, grad_cost, inertia_weighted_pinv, task_jacobian


class Gauss(Controller):
    """Controller 6, Khatib (1987), eqs. (50)-(56): C and g compensated in operational space only,

        tau = J^T M-bar (x_r-ddot - J-dot q-dot + J M^-1 (C + g)) + (I - J^T J-bar^T) tau_null,   (56)

    with tau_null = -K_qd q-dot - alpha grad g (Section 3.3.1). The null-space part of gravity is not compensated:
    at rest, tau = J^T J-bar^T g, not g (what motivates controller 7).
    """

    number = 6

    def _torque(self, q, qd, t, target, dt):
        g = self.gains
        J, dJdq = task_jacobian(t, target.m)
        Jbar, Mbar = inertia_weighted_pinv(J, t.M)
        F = Mbar @ (acceleration_reference(t, target, g) - dJdq) + Jbar.T @ t.h  # eqs. (51)-(53)
        tau_null = -g.Kqd * qd - g.alpha * grad_cost(q, g)
        return J.T @ F + tau_null - J.T @ (Jbar.T @ tau_null)  # eq. (55)


class DynamicalDecoupling(Controller):
    """Controller 7, eqs. (58)-(60): C and g compensated in joint space, torque null space:

        tau = C + g + J^T M-bar (x_r-ddot - J-dot q-dot) + (I - J^T J-bar^T)(-K_qd q-dot - alpha grad g)
    """

    number = 7

    def _torque(self, q, qd, t, target, dt):
        g = self.gains
        J, dJdq = task_jacobian(t, target.m)
        Jbar, Mbar = inertia_weighted_pinv(J, t.M)
        F = Mbar @ (acceleration_reference(t, target, g) - dJdq)  # eq. (59)
        tau_null = -g.Kqd * qd - g.alpha * grad_cost(q, g)  # eq. (60)
        return t.h + J.T @ F + tau_null - J.T @ (Jbar.T @ tau_null)  # eq. (58)


class DynamicalDecouplingM(Controller):
    """Controller 8, eqs. (63)-(66): the null-space command is an acceleration premultiplied by M:

        tau = M (J-bar (x_r-ddot - J-dot q-dot) + (I - J-bar J) q0-ddot) + C + g,  q0-ddot = -K_qd q-dot - alpha grad g
    """

    number = 8

    def _torque(self, q, qd, t, target, dt):
        g = self.gains
        J, dJdq = task_jacobian(t, target.m)
        Jbar, _ = inertia_weighted_pinv(J, t.M)
        qdd_0 = -g.Kqd * qd - g.alpha * grad_cost(q, g)  # eq. (66)
        qdd = Jbar @ (acceleration_reference(t, target, g) - dJdq) + qdd_0 - Jbar @ (J @ qdd_0)
        return t.M @ qdd + t.h  # eq. (64)
