"""What the eight controllers share: the task-space references of Sections 3 and 4, pseudo-inverses, the
null-space cost of eq. (9), and the Controller base that validates once and computes per step."""

from __future__ import annotations

import numpy as np

from ..model.dynamics import ControllerModel, RigidBodyTerms
from ..model.filters import FilteredDerivative
from ..model.spatial import orientation_error
from . import kernels
from .catalog import CONTROLLERS, ControllerInfo
from .gains import Gains
from .target import Target


def pinv(J: np.ndarray) -> np.ndarray:
    """Moore-Penrose pseudo-inverse of a full-row-rank J: J^+ = J^T (J J^T)^-1 (Section 2), by one SPD solve."""
    return np.linalg.solve(J @ J.T, J).T  # (n, m)


def inertia_weighted_pinv(J: np.ndarray, M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """J-bar = M^-1 J^T (J M^-1 J^T)^-1 and the task-space inertia M-bar = (J M^-1 J^T)^-1, eq. (50)."""
    MinvJt = np.linalg.solve(M, J.T)  # (n, m)
    Lambda = np.linalg.inv(J @ MinvJt)  # (m, m)
    return MinvJt @ Lambda, Lambda


def grad_cost(q: np.ndarray, gains: Gains) -> np.ndarray:
    """Gradient of the null-space cost eq. (9): grad g = K_w (q - q_rest)."""
    return gains.Kw * (q - gains.q_rest)


def task_jacobian(t: RigidBodyTerms, m: int) -> tuple[np.ndarray, np.ndarray]:
    """The rows of J and J-dot q-dot that the task controls: position (m = 3) or position and orientation (m = 6)."""
    return t.J[:m], t.dJdq[:m]


def velocity_reference(t: RigidBodyTerms, target: Target, gains: Gains) -> np.ndarray:
    """x_r-dot of eq. (10), with orientation eqs. (74)-(76): [p_d' + Kp (p_d - p); omega_d - Ko e_o]."""
    pd_r = target.v + gains.Kp * (target.p - t.p)  # eq. (74)
    if target.quat is None:
        return pd_r
    omega_r = target.omega - gains.Ko * orientation_error(target.quat, t.quat)  # eq. (75)
    return np.concatenate((pd_r, omega_r))  # eq. (76)


def acceleration_reference(t: RigidBodyTerms, target: Target, gains: Gains) -> np.ndarray:
    """x_r-ddot of eq. (26), with orientation eqs. (77)-(79).

    Eqs. (44)-(46) and (54) print K_p in front of e-dot; as eqs. (26), (41) and (57) show, it is K_d.
    """
    pdd_r = target.a + gains.Kd * (target.v - t.twist[:3]) + gains.Kp * (target.p - t.p)  # eq. (77)
    if target.quat is None:
        return pdd_r
    e_o = orientation_error(target.quat, t.quat)
    omegad_r = target.omegadot + gains.Ka * (target.omega - t.twist[3:]) - gains.Ko * e_o  # eq. (78)
    return np.concatenate((pdd_r, omegad_r))  # eq. (79)


class Controller:
    """Base of the eight: `reset(q, qd)` then `torque(q, qd, target, dt)` once per control step.

    `torque` checks its arguments and calls `command(q, qd, x_d, m, dt)`, the per-step entry the runner calls
    directly: x_d the packed target (Target.vector()), m its dimension. A command is one pinocchio pass
    (ControllerModel.update) and one compiled call (control.kernels) on it.
    """

    number: int = 0  # the paper's number; its name and label are in catalog.CONTROLLERS

    @property
    def info(self) -> ControllerInfo:
        return CONTROLLERS[self.number]

    def __init__(self, model: ControllerModel, gains: Gains, derivative_cutoff: float | None = None,
                 anchored_reference: bool = False):
        """derivative_cutoff [Hz]: low-pass on the numerical derivatives of controllers 1-3 (None: raw).
        anchored_reference: controller 1's integration of eq. (13) restarts from the measured q at every step
        (VelocityIntegrated); the other laws keep no joint reference and ignore it."""
        if not isinstance(gains, Gains):
            raise ValueError(f"gains must be an opspace_lab.Gains, got {type(gains).__name__}")
        n = model.n
        if gains.q_rest.shape != (n,):
            raise ValueError(f"gains.q_rest must have shape ({n},) for this robot, got {gains.q_rest.shape}")
        self.model = model
        self.gains = gains
        self.gain_vector = kernels.gain_vector(gains)  # packed once: the compiled laws' form
        self.n = n
        self.derivative = FilteredDerivative(derivative_cutoff)
        self.anchored_reference = bool(anchored_reference)
        self._was_reset = False

    def reset(self, q: np.ndarray, qd: np.ndarray) -> None:
        """Start from the measured state (bumpless: internal references begin where the arm is).

        Stateful controllers (1, 2, 3) extend this; `command` resets on its first call if nobody did.
        """
        self._check(q, qd)
        self.derivative.reset()
        self._was_reset = True

    def torque(self, q: np.ndarray, qd: np.ndarray, target: Target, dt: float) -> np.ndarray:
        """Joint torques [N m] (n,) for the measured state and the desired hand motion."""
        self._check(q, qd)
        if not dt > 0:
            raise ValueError(f"dt must be > 0 [s], got {dt!r}")
        return self.command(q, qd, target.vector(), target.m, dt)

    def _check(self, q, qd) -> None:
        for name, v in (("q", q), ("qd", qd)):
            if not isinstance(v, np.ndarray) or v.shape != (self.n,):
                raise ValueError(f"{name} must be a numpy array of shape ({self.n},), got {np.shape(v)}")

    def command(self, q: np.ndarray, qd: np.ndarray, x_d: np.ndarray, m: int, dt: float) -> np.ndarray:
        """tau [N m] from the measured state (arrays of shape (n,)) and the packed target x_d (19,) of dimension m,
        without checks: the laws 4-8, one function of the model's terms each (kernels.law_on_pass)."""
        if not self._was_reset:
            self.reset(q, qd)
        model = self.model
        model.update(q, qd)
        return kernels.law_on_pass(self.number, *model.raw, x_d, m, self.gain_vector, q, qd)
