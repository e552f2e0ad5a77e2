"""Velocity-based control, Section 3.1: resolved motion rate control (Liegeois 1977) plus inverse dynamics."""

from __future__ import annotations

from . import kernels
from .law import Controller, register


@register
class VelocityIntegrated(Controller):
    """Controller 1, eqs. (10)-(14): the reference joint velocity eq. (11), its numerical derivative eq. (12), and
    its integral eq. (13) to joint positions, servoed by computed torque with joint PD (on the reference state
    q_r, q_r-dot):

        tau = M(q_r) q_r-ddot + C(q_r, q_r-dot) + g(q_r) + K_qd (q_r-dot - q-dot) + K_qp (q_r - q)   (14)

    Where eq. (13)'s integration starts each step: from the previous q_r, as the equation reads (the default),
    or, with `anchored_reference`, from the measured q, q_r = q + q_r-dot dt, as SL's own implementation of this
    controller does on the robot: its comparison task sets the state handed to SL's inverseKinematics (which
    integrates that state forward by dt) to the measured joint state every task-servo tick (docs/controllers.md,
    "Controller 1 on the robot"). Anchored, K_qp (q_r - q) holds one step's motion instead of the integral of the
    task error of eq. (15).
    """

    number = 1

    def reset(self, q, qd):
        super().reset(q, qd)
        self.q_r = q.copy()

    def command(self, q, qd, x_d, m, dt):
        if not self._was_reset:
            self.reset(q, qd)
        model, gains = self.model, self.gain_vector
        model.update_kinematics(q)  # J and the hand pose at the measured q: all that eq. (11) needs
        if self.anchored_reference:
            self.q_r[:] = q
        mem, conf = self.derivative.buffers(self.n, dt)
        qd_r, qdd_r = kernels.integrated_reference(*model.kinematics, x_d, m, gains, q, dt, self.q_r, mem, conf)
        self.qd_r = qd_r
        return kernels.joint_pd(model.inverse_dynamics(self.q_r, qd_r, qdd_r), self.q_r, qd_r, q, qd, gains)


@register
class Velocity(Controller):
    """Controller 2, eqs. (10)-(12), (23): inverse dynamics at the measured state, no integrated joint reference:

        tau = M(q) q_r-ddot + C(q, q-dot) + g(q) + K_qd (q_r-dot - q-dot)   (23)

    with q_r-dot of eq. (11) and q_r-ddot its numerical derivative, eq. (12).
    """

    number = 2

    def command(self, q, qd, x_d, m, dt):
        if not self._was_reset:
            self.reset(q, qd)
        model = self.model
        model.update(q, qd)
        mem, conf = self.derivative.buffers(self.n, dt)
        return kernels.velocity_on_pass(*model.raw, x_d, m, self.gain_vector, q, qd, dt, mem, conf)
