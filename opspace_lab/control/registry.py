"""The eight laws keyed by the paper's numbers 1-8, and `make_controller`, which builds one on a model."""

from __future__ import annotations

from ..model.dynamics import ControllerModel
from .acceleration import Hsu, SimplifiedAcceleration, SimplifiedAccelerationM
from .catalog import controller_info
from .force import DynamicalDecoupling, DynamicalDecouplingM, Gauss
from .gains import Gains, paper_gains
from .law import Controller
from .velocity import Velocity, VelocityIntegrated

LAWS: dict[int, type[Controller]] = {c.number: c for c in (
    VelocityIntegrated, Velocity, Hsu, SimplifiedAccelerationM, SimplifiedAcceleration, Gauss, DynamicalDecoupling,
    DynamicalDecouplingM)}


def make_controller(key, model: ControllerModel, gains: Gains | None = None,
                    derivative_cutoff: float | None = None, anchored_reference: bool = False) -> Controller:
    """Build controller `key` (number or name) on `model`, with the paper's high gains unless `gains` is given.

    derivative_cutoff [Hz]: low-pass filter on the numerical derivatives of controllers 1-3 (None: raw).
    anchored_reference: controller 1 integrates eq. (13) from the measured q at every control step, as SL's
    comparison task does on the robot (VelocityIntegrated); False: from its own previous q_r, as eq. (13) reads."""
    info = controller_info(key)
    gains = gains if gains is not None else paper_gains(info.number, "high", model.robot)
    return LAWS[info.number](model, gains, derivative_cutoff, anchored_reference)
