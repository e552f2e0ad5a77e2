"""The eight laws keyed by the paper's numbers 1-8, and `make_controller`, which builds one on a model.

Each law class registers itself under its catalog row (law.register, at the class); importing the three family
modules here registers all of them, and `LAWS` is refused at import unless every catalog row has its law."""

from __future__ import annotations

from ..model.dynamics import ControllerModel
from . import acceleration, force, velocity  # noqa: F401  (their classes register themselves: law.register)
from .catalog import controller_info
from .gains import Gains, paper_gains
from .law import Controller, registered_laws

LAWS: dict[int, type[Controller]] = registered_laws()


def make_controller(key, model: ControllerModel, gains: Gains | None = None,
                    derivative_cutoff: float | None = None, anchored_reference: bool = False) -> Controller:
    """Build controller `key` (number or name) on `model`, with the paper's high gains unless `gains` is given.

    derivative_cutoff [Hz]: low-pass filter on the numerical derivatives of controllers 1-3 (None: raw).
    anchored_reference: controller 1 integrates eq. (13) from the measured q at every control step, as SL's
    comparison task does on the robot (VelocityIntegrated); False: from its own previous q_r, as eq. (13) reads."""
    info = controller_info(key)
    gains = gains if gains is not None else paper_gains(info.number, "high", model.robot)
    return LAWS[info.number](model, gains, derivative_cutoff, anchored_reference)
