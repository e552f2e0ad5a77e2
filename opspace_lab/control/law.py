"""What the eight controllers share: the Controller base that validates once and computes per step, and
`register`, which files each law class under its catalog row (catalog.CONTROLLERS) and checks the two agree.

The per-step arithmetic is in control.kernels (compiled); its readable numpy forms are in tests/numpy_laws.py."""

from __future__ import annotations

import numpy as np

from ..model.dynamics import ControllerModel
from ..model.filters import FilteredDerivative
from . import kernels
from .catalog import CONTROLLERS, ControllerInfo
from .gains import Gains
from .target import Target


class Controller:
    """Base of the eight: `reset(q, qd)` then `torque(q, qd, target, dt)` once per control step.

    `torque` checks its arguments and calls `command(q, qd, x_d, m, dt)`, the per-step entry the runner calls
    directly: x_d the packed target (Target.vector()), m its dimension. A command is one pinocchio pass
    (ControllerModel.update) and one compiled call (control.kernels) on it.
    """

    number: int = 0  # the paper's number: its catalog row (name, label, equations, gains, lesson) is the rest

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
        without argument checks (the torque is checked for NaN/inf): the laws 4-8, one function of the model's
        terms each (kernels.law_on_pass)."""
        if not self._was_reset:
            self.reset(q, qd)
        model = self.model
        model.update(q, qd)
        return kernels.law_on_pass(self.number, *model.raw, x_d, m, self.gain_vector, q, qd)


_REGISTERED: dict[int, type[Controller]] = {}


def register(cls: type[Controller]) -> type[Controller]:
    """Class decorator: file a law under its catalog row, CONTROLLERS[cls.number]. Checks that the row exists
    (with its lesson and gains: a row is checked when built), that the class's docstring names the controller
    and cites the row's equations, that a law without its own `command` is one kernels.law_on_pass computes, and
    that no other class has the number. ValueError naming what is wrong, at import."""
    if not (isinstance(cls, type) and issubclass(cls, Controller)):
        raise ValueError(f"register takes a Controller subclass, got {cls!r}")
    info = CONTROLLERS.get(cls.number)
    if info is None:
        raise ValueError(f"law {cls.__name__}: number {cls.number!r} has no catalog row; rows: "
                         f"{', '.join(map(str, CONTROLLERS))} (control/catalog.py)")
    doc = cls.__doc__ or ""
    if f"Controller {info.number}" not in doc or info.equations not in doc:
        raise ValueError(f"law {cls.__name__}: its docstring must name 'Controller {info.number}' and cite its "
                         f"catalog row's equations {info.equations!r}")
    if cls.command is Controller.command and info.number not in kernels.SHARED_PASS:
        raise ValueError(f"law {cls.__name__}: controller {info.number} is not one kernels.law_on_pass computes "
                         f"({kernels.SHARED_PASS}); give it its own command")
    other = _REGISTERED.get(info.number)
    if other is not None and (other.__module__, other.__qualname__) != (cls.__module__, cls.__qualname__):
        raise ValueError(f"law {cls.__name__}: controller {info.number} is already {other.__name__}")
    _REGISTERED[info.number] = cls
    return cls


def registered_laws() -> dict[int, type[Controller]]:
    """The registered law classes by number; ValueError unless every catalog row has one."""
    missing = sorted(set(CONTROLLERS) - set(_REGISTERED))
    if missing:
        raise ValueError(f"controllers {missing} have a catalog row but no registered law class")
    return {n: _REGISTERED[n] for n in sorted(_REGISTERED)}
