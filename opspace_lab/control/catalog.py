"""The paper's eight controllers by number (Section 3): number, short name, the paper's name and family.

A pure table: gains, the laws, the studies and the GUI look controllers up here; the law classes themselves are
in `registry` (which `make_controller` builds from)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ControllerInfo:
    number: int  # the paper's number, 1-8
    name: str  # short identifier, usable on the command line
    label: str  # the paper's name
    family: str  # "velocity" (Section 3.1), "acceleration" (3.2) or "force" (3.3)


CONTROLLERS: dict[int, ControllerInfo] = {i.number: i for i in (
    ControllerInfo(1, "velocity_integrated", "Velocity-based control with joint velocity integration", "velocity"),
    ControllerInfo(2, "velocity", "Velocity-based control without joint velocity integration", "velocity"),
    ControllerInfo(3, "hsu", "Acceleration-based control (Hsu et al. 1989)", "acceleration"),
    ControllerInfo(4, "simplified_accel_m", "Simplified acceleration control var. 1 (with M in the null space)",
                   "acceleration"),
    ControllerInfo(5, "simplified_accel", "Simplified acceleration control var. 2 (without M in the null space)",
                   "acceleration"),
    ControllerInfo(6, "gauss", "Gauss control (Khatib 1987)", "force"),
    ControllerInfo(7, "dyn_decoupling", "Dynamical decoupling control var. 1 (without M in the null space)", "force"),
    ControllerInfo(8, "dyn_decoupling_m", "Dynamical decoupling control var. 2 (with M in the null space)", "force"),
)}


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
