"""Acceleration-based control, Section 3.2: a reference joint acceleration by eq. (6), then inverse dynamics."""

from __future__ import annotations

from . import kernels
from .law import Controller, task_jacobian


class Hsu(Controller):
    """Controller 3, Hsu et al. (1989), in the equivalent form of eqs. (32)-(35):

        tau      = M q_r-ddot + C + g                                                   (32)
        q_r-ddot = J^+ (x_r-ddot - J-dot q-dot) + (I - J^+ J) xi_2                       (34)
        xi_2     = J^+-dot J (q-dot - xi_1) + xi_1-dot - K_N (I - J^+ J)(q-dot - xi_1)   (35)

    with xi_1 = h = -alpha grad g. The derivative of the pseudo-inverse is taken numerically, as on the robot: a
    backward difference over one control period (zero on the first step, low-passed if the controller is given a
    derivative_cutoff). xi_1-dot = -alpha K_w q-dot is exact,
    since grad g is linear in q. (Eq. (36) prints +grad-g-dot for this term; (35) with xi_1 = -alpha grad g gives
    -alpha grad-g-dot, which is what is implemented.)
    """

    number = 3

    def _torque(self, q, qd, t, target, dt):
        J, dJdq = task_jacobian(t, target.m)
        Jp = kernels.pinv(J)  # (n, m)
        if self.derivative.prev is not None and self.derivative.prev.shape != Jp.shape:
            self.derivative.reset()  # the task dimension changed
        Jp_dot = self.derivative(Jp, dt)  # (n, m), backward difference (filtered if configured)
        qdd_r = kernels.hsu_acceleration(J, dJdq, t.p, t.twist, t.quat, target.vector(), self.gain_vector, q, qd,
                                         Jp, Jp_dot)  # eqs. (34)-(35)
        return t.M @ qdd_r + t.h  # eq. (32)


class SimplifiedAccelerationM(Controller):
    """Controller 4, eqs. (38)-(40): the null-space term is an acceleration, so M premultiplies it (eq. (42)):

        tau = M (J^+ (x_r-ddot - J-dot q-dot) + (I - J^+ J) xi_2) + C + g,   xi_2 = -K_qd q-dot - alpha grad g
    """

    number = 4

    law = staticmethod(kernels.simplified_acceleration_m)


class SimplifiedAcceleration(Controller):
    """Controller 5, eqs. (43)-(46): the null-space term is a torque, not premultiplied by M:

        tau = M J^+ (x_r-ddot - J-dot q-dot) + C + g + (I - J^+ J)(-K_qd q-dot - alpha grad g)   (44)
    """

    number = 5

    law = staticmethod(kernels.simplified_acceleration)
