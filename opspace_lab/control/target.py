"""The desired hand motion at one instant: x_d, x_d-dot, x_d-ddot of Section 2, with orientation (Section 4)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Target.vector()'s layout (19,), model.packed.TARGET, the packed target the compiled laws read by these names
# (control.kernels): p_d [m], p_d-dot [m/s], p_d-ddot [m/s^2], alpha_d (w x y z; zeros for a position task),
# omega_d [rad/s], omega_d-dot [rad/s^2].
from ..model.packed import A_D, OMEGA_D, OMEGADOT_D, P_D, QUAT_D, TARGET_SIZE, V_D

_ZERO3 = np.zeros(3)
_ZERO3.setflags(write=False)
_ZERO_ORIENTATION = np.zeros(TARGET_SIZE - QUAT_D.start)  # a position task's quat_d, omega_d, omegadot_d
_ZERO_RATES = np.zeros(TARGET_SIZE - OMEGA_D.start)  # a held orientation's omega_d, omegadot_d


def _vec(name: str, v, size: int) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.shape != (size,):
        raise ValueError(f"Target.{name} must have shape ({size},), got {a.shape}")
    if not np.isfinite(a.sum()):  # one reduction: a NaN or inf anywhere makes the sum non-finite
        raise ValueError(f"Target.{name} must be finite, got {a}")
    return a


@dataclass(frozen=True, eq=False)
class Target:
    """p_d [m], p_d-dot [m/s], p_d-ddot [m/s^2] and optionally alpha_d (unit quaternion w x y z), omega_d [rad/s],
    omega_d-dot [rad/s^2], all in world coordinates. quat None -> position-only task (m = 3), else m = 6."""

    p: np.ndarray
    v: np.ndarray | None = None  # None -> zero
    a: np.ndarray | None = None  # None -> zero
    quat: np.ndarray | None = None
    omega: np.ndarray | None = None
    omegadot: np.ndarray | None = None

    def __post_init__(self):
        s = object.__setattr__
        s(self, "p", _vec("p", self.p, 3))
        s(self, "v", _ZERO3 if self.v is None else _vec("v", self.v, 3))
        s(self, "a", _ZERO3 if self.a is None else _vec("a", self.a, 3))
        if self.quat is None:
            if self.omega is not None or self.omegadot is not None:
                raise ValueError("Target.omega / omegadot given without Target.quat")
            return
        quat = _vec("quat", self.quat, 4)
        norm = np.linalg.norm(quat)
        if abs(norm - 1.0) > 1e-6:
            raise ValueError(f"Target.quat must be a unit quaternion (w x y z), got norm {norm:.6g}")
        s(self, "quat", quat / norm)
        s(self, "omega", _ZERO3 if self.omega is None else _vec("omega", self.omega, 3))
        s(self, "omegadot", _ZERO3 if self.omegadot is None else _vec("omegadot", self.omegadot, 3))

    @classmethod
    def of_task(cls, p: np.ndarray, v: np.ndarray, a: np.ndarray, quat: np.ndarray | None = None) -> Target:
        """A Target from a task's own (finite, well-shaped) arrays, without the checks of the constructor: the
        per-step path of the nine tasks. `quat` must be a unit quaternion (the task's start orientation);
        orientation targets are fixed (omega = omega-dot = 0), as in the paper's tasks 7-8."""
        t = object.__new__(cls)
        s = object.__setattr__
        vector = np.concatenate((p, v, a, _ZERO_ORIENTATION) if quat is None else (p, v, a, quat, _ZERO_RATES))
        s(t, "_vector", vector)  # the packed form the compiled laws take (control.kernels)
        s(t, "p", vector[P_D])
        s(t, "v", vector[V_D])
        s(t, "a", vector[A_D])
        s(t, "quat", None if quat is None else vector[QUAT_D])
        s(t, "omega", None if quat is None else vector[OMEGA_D])
        s(t, "omegadot", None if quat is None else vector[OMEGADOT_D])
        return t

    def vector(self) -> np.ndarray:
        """(19,): p, v, a, quat (zeros for a position task), omega, omegadot (P_D ... OMEGADOT_D), as
        control.kernels takes them."""
        vector = self.__dict__.get("_vector")
        if vector is None:
            vector = np.zeros(TARGET_SIZE)
            vector[P_D], vector[V_D], vector[A_D] = self.p, self.v, self.a
            if self.quat is not None:
                vector[QUAT_D], vector[OMEGA_D], vector[OMEGADOT_D] = self.quat, self.omega, self.omegadot
            object.__setattr__(self, "_vector", vector)
        return vector

    @property
    def m(self) -> int:
        """Task dimension: 3 (position) or 6 (position and orientation)."""
        return 3 if self.quat is None else 6
