"""The plant knobs, declared once: one field of `Knobs` per knob, what `run_experiment`, the command line's knob
flags and the browser's knob controls are generated from (a new knob is one field here, and its check in
`Preset.with_knobs`, the one validator of knob values).

Each knob changes one effect of Sections 5, 6.2 and 7 on top of a preset (docs/results.md, "Presets"); None keeps the
preset's value. A field's metadata says how it is shown:

    unit     the SI unit, or what it is relative to
    help     the command line's help text (flag --<name with dashes>, a float; `nargs`, `metavar` where given)
    label    the browser's label
    gui      (lo, hi, step) of the browser's number control, for the knobs the browser shows as numbers
    choices  the browser's dropdown options (control_rate: the divisors of the 1080 Hz physics rate)
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields

import numpy as np


def knob(unit: str, help: str, **meta):
    """A Knobs field: default None (the preset's value), with its unit, help text and display metadata."""
    return field(default=None, metadata={"unit": unit, "help": help, **meta})


@dataclass(frozen=True)
class Knobs:
    """The plant knobs; None = the preset's value. Values are checked where they are applied (Preset.with_knobs)."""

    model_error: float | None = knob(
        "relative", "relative error of the model's inertias [0, 1]", label="model_error", gui=(0.0, 1.0, 0.001))
    payload: float | None = knob(
        "kg", "mass at the hand, plant only [kg]", label="payload", gui=(0.0, 5.0, 0.005))
    control_rate: float | None = knob(
        "Hz", "controller rate [Hz], a divisor of 1080", label="Control rate [Hz]",
        choices=("1080", "540", "360", "270", "216", "180", "120"))
    sensor_noise: float | None = knob(
        "rad", "joint angle noise std [rad]", label="sensor_noise", gui=(0.0, 0.01, 1e-5))
    torque_bias: float | tuple | None = knob(
        "N m", "constant joint torque error of the plant [N m]: one value for every joint, or one per joint",
        label="torque_bias", nargs="+", metavar="TAU")
    coulomb: float | None = knob(
        "x the preset's", "scale on the plant's Coulomb friction (1: the preset's)", label="coulomb")
    actuator_lag: float | None = knob(
        "s", "first-order lag of the plant's actuators [s]", label="actuator_lag")
    mass_matrix_error: float | None = knob(
        "relative", "diagnostic: relative error of only the M the controller sees [0, 1]", label="mass_matrix_error")
    gravity_error: float | None = knob(
        "relative", "diagnostic: relative error of only the g the controller sees [0, 1]", label="gravity_error")

    def set(self) -> dict:
        """The knobs that are set (not None), name -> a plain JSON-able value (a sequence as a list)."""
        return {f.name: _plain(getattr(self, f.name)) for f in fields(self) if getattr(self, f.name) is not None}

    @classmethod
    def from_dict(cls, d: Mapping) -> Knobs:
        """Knobs from name -> value (None = the preset's); an unknown name is an error naming the allowed ones."""
        if not isinstance(d, Mapping):
            raise TypeError(f"knobs must be a mapping of knob name to value, got {type(d).__name__}")
        names = [f.name for f in fields(cls)]
        unknown = sorted(set(d) - set(names), key=str)
        if unknown:
            raise ValueError(f"unknown knob(s) {unknown}; allowed: {', '.join(names)}")
        return cls(**d)


def knob_fields(cls: type[Knobs] = Knobs) -> tuple:
    """The knobs' dataclass fields, in their declared order (of Knobs, or of a class derived from it)."""
    return fields(cls)


def as_knobs(knobs, cls: type[Knobs] = Knobs) -> Knobs:
    """Knobs from a Knobs, a mapping of name -> value, or None (none set)."""
    if knobs is None:
        return cls()
    if isinstance(knobs, Knobs):
        return knobs
    return cls.from_dict(knobs)


def _plain(v):
    if isinstance(v, (np.ndarray, np.generic, tuple, list)):
        return np.asarray(v).tolist()
    return v


__all__ = ["Knobs", "as_knobs", "knob", "knob_fields"]
