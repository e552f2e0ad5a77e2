"""Velocity-based control, Section 3.1: resolved motion rate control (Liegeois 1977) plus inverse dynamics."""

from __future__ import annotations

from . import kernels
from .law import Controller, task_jacobian


class _VelocityBased(Controller):
    """Shared reference joint velocity eq. (11) and its numerical derivative eq. (12)."""

    def reset(self, q, qd):
        super().reset(q, qd)
        self.q_r = q.copy()

    def _reference(self, q, t, target, dt):
        """q_r-dot of eq. (11) and q_r-ddot of eq. (12)."""
        J, _ = task_jacobian(t, target.m)
        # eq. (11): q_r-dot = J^+ x_r-dot - alpha (I - J^+ J) grad g
        qd_r = kernels.velocity_reference_joint(J, t.p, t.quat, target.vector(), self.gain_vector, q)
        self.qd_r = qd_r
        return qd_r, self.derivative(qd_r, dt)  # eq. (12): backward difference (filtered if configured)


class VelocityIntegrated(_VelocityBased):
    """Controller 1, eqs. (10)-(14): the reference is integrated to joint positions and servoed by computed
    torque with joint PD (on the reference state q_r, q_r-dot):

        tau = M(q_r) q_r-ddot + C(q_r, q_r-dot) + g(q_r) + K_qd (q_r-dot - q-dot) + K_qp (q_r - q)   (14)
    """

    number = 1

    def _torque(self, q, qd, t, target, dt):
        qd_r, qdd_r = self._reference(q, t, target, dt)
        self.q_r = self.q_r + qd_r * dt  # eq. (13)
        g = self.gains
        return self.model.inverse_dynamics(self.q_r, qd_r, qdd_r) + g.Kqd * (qd_r - qd) + g.Kqp * (self.q_r - q)


class Velocity(_VelocityBased):
    """Controller 2, eq. (23): inverse dynamics at the measured state, no integrated joint reference:

        tau = M(q) q_r-ddot + C(q, q-dot) + g(q) + K_qd (q_r-dot - q-dot)   (23)
    """

    number = 2

    def _torque(self, q, qd, t, target, dt):
        qd_r, qdd_r = self._reference(q, t, target, dt)
        return t.M @ qdd_r + t.h + self.gains.Kqd * (qd_r - qd)
