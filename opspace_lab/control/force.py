"""Force-based control, Section 3.3: the inertia-weighted pseudo-inverse J-bar = M^-1 J^T (J M^-1 J^T)^-1."""

from __future__ import annotations

from .law import Controller, register


@register
class Gauss(Controller):
    """Controller 6, Khatib (1987), eqs. (50)-(56): C and g compensated in operational space only,

        tau = J^T M-bar (x_r-ddot - J-dot q-dot + J M^-1 (C + g)) + (I - J^T J-bar^T) tau_null,   (56)

    with tau_null = -K_qd q-dot - alpha grad g (Section 3.3.1). The null-space part of gravity is not compensated:
    at rest, tau = J^T J-bar^T g, not g (what motivates controller 7).
    """

    number = 6


@register
class DynamicalDecoupling(Controller):
    """Controller 7, eqs. (58)-(60): C and g compensated in joint space, torque null space:

        tau = C + g + J^T M-bar (x_r-ddot - J-dot q-dot) + (I - J^T J-bar^T)(-K_qd q-dot - alpha grad g)
    """

    number = 7


@register
class DynamicalDecouplingM(Controller):
    """Controller 8, eqs. (63)-(66): the null-space command is an acceleration premultiplied by M:

        tau = M (J-bar (x_r-ddot - J-dot q-dot) + (I - J-bar J) q0-ddot) + C + g,  q0-ddot = -K_qd q-dot - alpha grad g
    """

    number = 8
