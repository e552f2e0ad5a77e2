"""The built-in laws keyed by their catalog numbers (catalog.CONTROLLERS: the paper's 1-8, and any row added to
it), and `make_controller`, which builds one on a model.

Each law class registers itself under its catalog row (law.register, at the class); importing the three family
modules here registers the paper's eight, and `LAWS` is refused at import unless every catalog row has its law.
A built-in whose law the runner's compiled step does not compute (a number outside COMPILED: a row with a law
class of its own Python `command`) is stepped from Python, as an own law is (`PythonStepped`)."""

from __future__ import annotations

from ..model.dynamics import ControllerModel
from . import acceleration, force, kernels, velocity  # noqa: F401  (their classes register themselves: law.register)
from .catalog import controller_info
from .gains import Gains, paper_gains
from .law import Controller, registered_laws

LAWS: dict[int, type[Controller]] = registered_laws()

# The laws the runner's compiled step computes itself (run.kernel.law: 1, 2 and 3 by their kernels, the others by
# kernels.law_on_pass_in): a Controller of any other number is handed to the runner as a PythonStepped law.
COMPILED = (1, 2, 3, *kernels.SHARED_PASS)


class PythonStepped:
    """A built-in law the compiled step does not compute, handed to the Runner as an own law is: not a Controller,
    so the runner calls its `command(q, qd, x_d, m, dt)` from Python at every control tick (Runner._given) instead
    of binding a compiled law by number. Everything else (reset, torque, info, gains, model, number) is the law's
    own: `law`."""

    def __init__(self, law: Controller):
        self.law = law

    def __getattr__(self, name):
        if name == "law":  # not set yet (a copy being built): no recursion
            raise AttributeError(name)
        return getattr(self.law, name)

    def __repr__(self) -> str:
        return f"PythonStepped({type(self.law).__name__}, controller {self.law.number})"


def make_controller(key, model: ControllerModel, gains: Gains | None = None,
                    derivative_cutoff: float | None = None, anchored_reference: bool = False):
    """Build controller `key` (number or name) on `model`, with the paper's high gains unless `gains` is given: a
    Controller, or for a built-in outside COMPILED the PythonStepped law around one.

    derivative_cutoff [Hz]: low-pass filter on the numerical derivatives of controllers 1-3 (None: raw).
    anchored_reference: controller 1 integrates eq. (13) from the measured q at every control step, as SL's
    comparison task does on the robot (VelocityIntegrated); False: from its own previous q_r, as eq. (13) reads."""
    info = controller_info(key)
    gains = gains if gains is not None else paper_gains(info.number, "high", model.robot)
    law = registered_laws()[info.number](model, gains, derivative_cutoff, anchored_reference)
    return law if info.number in COMPILED else PythonStepped(law)
