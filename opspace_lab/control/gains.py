"""Controller gains with the paper's symbols, and the settings of Section 6.1 (footnote 4), built from each
controller's catalog row (catalog.PaperGains: its Kp, Ko, kind of null space, K_N).

    Kp, Kd   task-space position stiffness [1/s^2] (velocity-based: [1/s]) and damping [1/s], per axis (3,)
    Ko, Ka   task-space orientation stiffness [1/s^2] (velocity-based: [1/s]) and damping [1/s], per axis (3,)
    Kqp, Kqd joint-space PD gains (n,): [N m/rad], [N m s/rad]; in an M-premultiplied null space Kqd is [1/s]
    alpha    step size on the null-space cost gradient of eq. (9) (units: see docs/controllers.md, "Gains")
    Kw       diagonal of K_w in eq. (9) (n,), positive; q_rest its rest posture (n,) [rad]
    KN       Hsu et al.'s null-space velocity gain, eq. (28) (n,) [1/s]
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace

import numpy as np

from ..model.robot import Robot, load_robot
from .catalog import NULL_SPACES, controller_info

SETTINGS = ("high", "low")  # Section 6.1: low = the high task-space gains halved


def _arr(name: str, v, size: int | None, positive: bool = False) -> np.ndarray:
    a = np.array(v, dtype=float)
    if size is not None:
        if a.ndim == 0:
            a = np.full(size, float(a))
        if a.shape != (size,):
            raise ValueError(f"gain {name} must be a scalar or have shape ({size},), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"gain {name} must be finite, got {a}")
    if positive and not np.all(a > 0):
        raise ValueError(f"gain {name} must be > 0, got {a}")
    if np.any(a < 0):
        raise ValueError(f"gain {name} must be >= 0, got {a}")
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Gains:
    """All gains of all eight controllers; each controller reads the ones its equations use."""

    Kp: np.ndarray
    Kd: np.ndarray
    Ko: np.ndarray
    Ka: np.ndarray
    Kqp: np.ndarray
    Kqd: np.ndarray
    alpha: float
    Kw: np.ndarray
    q_rest: np.ndarray
    KN: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def __post_init__(self):
        s = object.__setattr__
        for name in ("Kp", "Kd", "Ko", "Ka"):
            s(self, name, _arr(name, getattr(self, name), 3))
        n = np.atleast_1d(np.asarray(self.q_rest)).shape[0]
        for name in ("Kqp", "Kqd", "KN"):
            v = getattr(self, name)
            s(self, name, _arr(name, 0.0 if np.size(v) == 0 else v, n))
        s(self, "Kw", _arr("Kw", self.Kw, n, positive=True))
        q_rest = np.array(self.q_rest, dtype=float)
        if not np.all(np.isfinite(q_rest)):
            raise ValueError(f"q_rest must be finite, got {q_rest}")
        q_rest.setflags(write=False)
        s(self, "q_rest", q_rest)
        alpha = float(np.asarray(self.alpha))
        if not np.isfinite(alpha) or alpha < 0:
            raise ValueError(f"gain alpha must be a finite number >= 0, got {self.alpha!r}")
        s(self, "alpha", alpha)

    def replace(self, **changes) -> Gains:
        """A copy with some gains changed (validated again). Unknown names are an error."""
        names = {f.name for f in fields(self)}
        unknown = set(changes) - names
        if unknown:
            raise ValueError(f"unknown gain(s) {sorted(unknown)}; allowed: {sorted(names)}")
        return replace(self, **changes)

    def as_dict(self) -> dict:
        return {f.name: (v.tolist() if isinstance(v := getattr(self, f.name), np.ndarray) else v) for f in fields(self)}


def paper_gains(controller, setting: str = "high", robot: Robot | None = None) -> Gains:
    """The gains of Section 6.1 for a built-in controller (number or name) at the "high" or "low" task-space setting,
    from its catalog row (catalog.PaperGains): Kp, Ko halved at "low"; Kd = sqrt(Kp), Ka = sqrt(Ko) for the
    acceleration-level families, none for the velocity family; alpha and K_qd by the kind of null space (None:
    the robot's joint servo damping); K_qp, K_w, q_rest the robot's (SL's)."""
    info = controller_info(controller)
    if setting not in SETTINGS:
        raise ValueError(f"unknown gain setting {setting!r}; allowed: {', '.join(SETTINGS)}")
    robot = robot or load_robot()
    scale = 1.0 if setting == "high" else 0.5
    spec = info.gains
    assert spec is not None  # every row has its gains (checked when built)
    alpha, Kqd = NULL_SPACES[spec.null_space][:2]
    Kp, Ko = spec.Kp * scale, spec.Ko * scale
    damped = info.family != "velocity"
    Kd, Ka = (np.sqrt(Kp), np.sqrt(Ko)) if damped else (0.0, 0.0)
    return Gains(Kp=np.full(3, Kp), Kd=np.full(3, Kd), Ko=np.full(3, Ko), Ka=np.full(3, Ka),
                 Kqp=robot.joint_kp, Kqd=robot.joint_kd if Kqd is None else np.full(robot.n, Kqd), alpha=alpha,
                 Kw=robot.rest_weights, q_rest=robot.q_rest, KN=np.full(robot.n, spec.KN))
