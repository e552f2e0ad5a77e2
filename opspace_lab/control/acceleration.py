"""Acceleration-based control, Section 3.2: a reference joint acceleration by eq. (6), then inverse dynamics."""

from __future__ import annotations

from . import kernels
from .law import Controller, register


@register
class Hsu(Controller):
    """Controller 3, Hsu et al. (1989), eqs. (26), (32)-(35): x_r-ddot of eq. (26) fed to the equivalent form of
    eqs. (32)-(35),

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

    def command(self, q, qd, x_d, m, dt):
        if not self._was_reset:
            self.reset(q, qd)
        model = self.model
        model.update(q, qd)
        mem, conf = self.derivative.buffers(self.n * m, dt)  # J^+ (n, m): a new task dimension restarts it
        return kernels.hsu_on_pass(*model.raw, x_d, m, self.gain_vector, q, qd, dt, mem, conf)  # eqs. (32)-(35)


@register
class SimplifiedAccelerationM(Controller):
    """Controller 4, eqs. (38)-(40): the null-space term is an acceleration, so M premultiplies it (eq. (42)):

        tau = M (J^+ (x_r-ddot - J-dot q-dot) + (I - J^+ J) xi_2) + C + g,   xi_2 = -K_qd q-dot - alpha grad g
    """

    number = 4


@register
class SimplifiedAcceleration(Controller):
    """Controller 5, eqs. (43)-(46): the null-space term is a torque, not premultiplied by M:

        tau = M J^+ (x_r-ddot - J-dot q-dot) + C + g + (I - J^+ J)(-K_qd q-dot - alpha grad g)   (44)
    """

    number = 5
