"""The browser lab's controls, declared: one row per control (its folder, label, kind, options or range), and the
one validator that every value a client sends passes before anything acts on it (GUIDE, house rule 11).

A value from a browser is data, never a path or code: a dropdown takes only its listed options (the parameter
files among them come from the server's command line), a slider or number only a finite number (not a string,
not a bool) within its range, a checkbox only a bool, a button only a press. Pure functions and data: `app`
builds the GUI from CONTROLS and `gate` applies `check` to every incoming GUI message.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..control.catalog import CONTROLLERS
from ..control.tasks import TASKS
from ..plant.presets import PRESETS

TASK_CHOICES = (*TASKS, "hold")
CONTROL_RATES = ("1080", "540", "360", "270", "216", "180", "120")
CONTROLLER_CHOICES = tuple(f"{i.number}: {i.name}" for i in CONTROLLERS.values())  # full names: the lesson
RUN_BUTTONS = ("Pause", "Resume", "Reset")


@dataclass(frozen=True)
class Control:
    """One GUI control. kind: dropdown, slider, number, checkbox, buttons (a button group) or button."""

    key: str  # the LabApp attribute (and, for gains and knobs, the lab's name)
    folder: str
    label: str
    kind: str
    options: tuple = ()  # dropdown, buttons
    lo: float = 0.0  # slider, number
    hi: float = 0.0
    step: float = 0.0
    initial: object = None


GAINS = ("Kp", "Kd", "Ko", "Ka", "alpha")
KNOBS = ("model_error", "payload", "sensor_noise")

CONTROLS: tuple[Control, ...] = (
    Control("controller", "Run", "Controller", "dropdown", CONTROLLER_CHOICES, initial=CONTROLLER_CHOICES[4]),
    Control("task", "Run", "Task", "dropdown", TASK_CHOICES, initial="figure8_slow"),
    Control("setting", "Run", "Gain setting", "dropdown", ("high", "low"), initial="high"),
    Control("speed", "Run", "Speed (x real time)", "slider", lo=0.1, hi=1.0, step=0.05, initial=1.0),
    Control("run_buttons", "Run", "Sim", "buttons", RUN_BUTTONS),
    Control("push", "Run", "Push the elbow (10 N, 0.5 s)", "button"),
    Control("Kp", "Gains", "Kp", "slider", lo=0.0, hi=200.0, step=0.5, initial=0.0),
    Control("Kd", "Gains", "Kd", "slider", lo=0.0, hi=50.0, step=0.1, initial=0.0),
    Control("Ko", "Gains", "Ko", "slider", lo=0.0, hi=2000.0, step=5.0, initial=0.0),
    Control("Ka", "Gains", "Ka", "slider", lo=0.0, hi=100.0, step=0.5, initial=0.0),
    Control("alpha", "Gains", "alpha", "slider", lo=0.0, hi=50.0, step=0.1, initial=0.0),
    Control("kqd_scale", "Gains", "Kqd x (null-space damping)", "slider", lo=0.0, hi=5.0, step=0.05, initial=1.0),
    Control("drag_k", "Gains", "Drag stiffness [N/m]", "slider", lo=10.0, hi=2000.0, step=10.0, initial=300.0),
    Control("preset", "Model and plant", "Preset", "dropdown", tuple(PRESETS), initial="ideal"),
    Control("model", "Model and plant", "Controller's model", "dropdown", (), initial="preset's"),  # options: serve
    Control("rate", "Model and plant", "Control rate [Hz]", "dropdown", CONTROL_RATES, initial="1080"),
    Control("model_error", "Model and plant", "model_error", "number", lo=0.0, hi=1.0, step=0.001, initial=0.0),
    Control("payload", "Model and plant", "payload", "number", lo=0.0, hi=5.0, step=0.005, initial=0.0),
    Control("sensor_noise", "Model and plant", "sensor_noise", "number", lo=0.0, hi=0.01, step=1e-5, initial=0.0),
    Control("record", "Recording", "Record (.rrd)", "checkbox", initial=True),
)
BY_KEY = {c.key: c for c in CONTROLS}


def with_options(control: Control, options) -> Control:
    """The control with its options set where they are known only at start (the model menu)."""
    return Control(control.key, control.folder, control.label, control.kind, tuple(options), control.lo, control.hi,
                   control.step, control.initial)


def check(control: Control, value) -> tuple[bool, object, str]:
    """(accepted, value, reason): whether `value`, as a client sent it, is one `control` takes."""
    kind = control.kind
    if kind in ("dropdown", "buttons"):
        if isinstance(value, str) and value in control.options:
            return True, value, ""
        shown = repr(value) if len(repr(value)) <= 60 else repr(value)[:57] + "..."
        return False, None, f"{control.label} = {shown}: not one of its {len(control.options)} options"
    if kind in ("slider", "number"):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return False, None, f"{control.label} = {value!r:.60}: a number is needed"
        v = float(value)
        if not math.isfinite(v) or not control.lo <= v <= control.hi:
            return False, None, f"{control.label} = {v:g}: allowed {control.lo:g} to {control.hi:g}"
        return True, v, ""
    if kind == "checkbox":
        if isinstance(value, bool):
            return True, value, ""
        return False, None, f"{control.label} = {value!r:.60}: on or off only"
    if kind == "button":
        return True, value, ""
    raise ValueError(f"unknown control kind {kind!r}")
