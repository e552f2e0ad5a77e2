"""A law named on the command line: its spec (file and class), the error that names what went wrong with it, and the
contract's defaults. No numpy, no loading: control.guest runs the file, control.external names and describes it."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

LAW_PREFIX = "law:"
NULL_SPACE_CLAIMS = (None, "projected", "consistent")  # eq. (46)'s (I - J^+ J) projection; eqs. (55), (60), (64)
DEFAULT_GAINS_FROM = 5  # the paper's recommendation (Section 7): Kp, Kd, Ko, Ka, a torque null space


class LawError(ValueError):
    """A law that cannot be loaded, or that raised or returned a wrong torque: the message names the file, the
    class, the control step and the value, never the lab's own traceback."""


@dataclass(frozen=True)
class LawSpec:
    """A law named on the command line: `path` (absolute) and `class_name`. Picklable: a worker process loads the
    file itself (load_law)."""

    path: str
    class_name: str

    @property
    def tag(self) -> str:
        """What results, recordings and the live lab call it: "law:ClassName"."""
        return LAW_PREFIX + self.class_name

    def __str__(self) -> str:
        return f"{Path(self.path).name}:{self.class_name}"
