"""The paper's eight operational space controllers (Section 3), keyed by the paper's numbers 1-8."""

from __future__ import annotations

from dataclasses import dataclass

from ..dynamics import ControllerModel
from ..gains import Gains
from .acceleration import Hsu, SimplifiedAcceleration, SimplifiedAccelerationM
from .common import Controller
from .force import DynamicalDecoupling, DynamicalDecouplingM, Gauss
from .velocity import Velocity, VelocityIntegrated


@dataclass(frozen=True)
class ControllerInfo:
    number: int  # the paper's number, 1-8
    name: str  # short identifier, usable on the command line
    label: str  # the paper's name
    family: str  # "velocity", "acceleration" or "force"
    cls: type


_CLASSES = (
    (VelocityIntegrated, "velocity"),
    (Velocity, "velocity"),
    (Hsu, "acceleration"),
    (SimplifiedAccelerationM, "acceleration"),
    (SimplifiedAcceleration, "acceleration"),
    (Gauss, "force"),
    (DynamicalDecoupling, "force"),
    (DynamicalDecouplingM, "force"),
)
CONTROLLERS: dict[int, ControllerInfo] = {
    c.number: ControllerInfo(c.number, c.name, c.label, family, c) for c, family in _CLASSES
}


def controller_info(key) -> ControllerInfo:
    """Look a controller up by its paper number (1-8, int or digit string) or its name."""
    if isinstance(key, ControllerInfo):
        return key
    if isinstance(key, str) and key.strip().isdigit():
        key = int(key)
    if isinstance(key, int) and not isinstance(key, bool) and key in CONTROLLERS:
        return CONTROLLERS[key]
    for info in CONTROLLERS.values():
        if key == info.name:
            return info
    allowed = ", ".join(f"{i.number} ({i.name})" for i in CONTROLLERS.values())
    raise ValueError(f"unknown controller {key!r}; allowed: {allowed}")


def make_controller(key, model: ControllerModel, gains: Gains | None = None,
                    derivative_cutoff: float | None = None) -> Controller:
    """Build controller `key` (number or name) on `model`, with the paper's high gains unless `gains` is given.

    derivative_cutoff [Hz]: low-pass filter on the numerical derivatives of controllers 1-3 (None: raw)."""
    from ..gains import paper_gains

    info = controller_info(key)
    gains = gains if gains is not None else paper_gains(info.number, "high", model.robot)
    return info.cls(model, gains, derivative_cutoff)


__all__ = ["CONTROLLERS", "Controller", "ControllerInfo", "controller_info", "make_controller"]
