"""The desired hand motion at one instant: x_d, x_d-dot, x_d-ddot of Section 2, with orientation (Section 4)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

_ZERO3 = np.zeros(3)
_ZERO3.setflags(write=False)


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

    @property
    def m(self) -> int:
        """Task dimension: 3 (position) or 6 (position and orientation)."""
        return 3 if self.quat is None else 6
