"""The browser lab's controls, declared: one row per control (its folder, label, kind, the command it posts,
options or range), and the one validator that every value a client sends passes before anything acts on it
(GUIDE, house rule 11). A new control is one row; a row without a command cannot be built (TypeError at import).

A value from a browser is data, never a path or code: a dropdown takes only its listed options (the parameter
files among them come from the server's command line), a slider or number only a finite number (not a string,
not a bool) within its range, a checkbox only a bool, a button only a press. Pure functions and data: `app`
builds the GUI from CONTROLS and `gate` applies `check` to every incoming GUI message.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import partial
from typing import Any

from ..control.catalog import CONTROLLERS, controller_info
from ..control.tasks import TASKS
from ..live import commands as cmd
from ..plant.knobs import knob_fields
from ..plant.presets import PRESETS

TASK_CHOICES = (*TASKS, "hold")
def controller_choice(c: int | str) -> str:
    """ArmSettings.controller -> its dropdown choice: "5: simplified_accel" (a law's is its tag)."""
    return c if isinstance(c, str) else f"{c}: {controller_info(c).name}"


def controller_choices() -> tuple[str, ...]:
    """One choice per built-in law of the catalog (control.catalog), in its order: full names, the lesson's."""
    return tuple(controller_choice(n) for n in CONTROLLERS)


CONTROLLER_CHOICES = controller_choices()  # the row's options at import; the app asks the catalog anew at start
RUN_BUTTONS = ("Pause", "Resume", "Reset")
C1_REFERENCES = ("printed: eq. (13)", "anchored: SL's 2019 port")  # Preset.anchored_reference, docs/family.md
NO_LESSON = "(no lesson)"
LESSON_STEPS = {"Back": -1, "Again": 0, "Next": 1}  # the lesson's previous step, this one from its start, the next
KINDS = ("dropdown", "slider", "number", "checkbox", "buttons", "button")


def controller_number(choice: str):
    """A controller choice -> its number, or a loaded law's tag "law:ClassName" as it stands (laws.LawTable checks
    it)."""
    return choice if str(choice).startswith("law:") else int(str(choice).split(":", 1)[0])


def arm_choice(i: int) -> str:
    return f"arm {i + 1}"


def arm_of_choice(choice: str) -> int:
    """An arm menu's choice ("arm 3") -> the arm's 0-based index."""
    return int(choice.split()[-1]) - 1


@dataclass(frozen=True)
class Control:
    """One GUI control. kind: dropdown, slider, number, checkbox, buttons (a button group) or button; command:
    (the accepted value, the panel's selected arm) -> the command it posts: a command for one arm names the
    selected arm's index (commands.ArmCommand), so the lab never resolves a selection."""

    key: str  # the LabApp attribute (and, for gains and knobs, the lab's name)
    folder: str
    label: str
    kind: str
    command: Callable[[Any, int], cmd.Command]
    options: tuple = ()  # dropdown, buttons
    lo: float = 0.0  # slider, number
    hi: float = 0.0
    step: float = 0.0
    initial: object = None

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"control {self.key!r}: unknown kind {self.kind!r}; allowed: {', '.join(KINDS)}")
        if not callable(self.command):
            raise TypeError(f"control {self.key!r}: its command must be a callable value -> Command")


def _run_button(value: str, arm: int) -> cmd.Command:
    return cmd.Reset() if value == "Reset" else cmd.Pause(value == "Pause")


def _gain(name: str, lo: float, hi: float, step: float, label: str | None = None, folder: str = "Gains") -> Control:
    """A gain's slider (its label with the unit under the selected controller: panel.gain_label)."""
    return Control(name, folder, label or name, "slider", partial(_set_gain, name), lo=lo, hi=hi, step=step,
                   initial=0.0)


def _set_gain(name: str, value: float, arm: int) -> cmd.Command:
    return cmd.SetGain(name, value, arm=arm)


def _set_knob(name: str, value: float | str, arm: int) -> cmd.Command:
    """A knob's number, or its dropdown's choice (a number as text)."""
    return cmd.SetKnob(name, float(value))


def knob_controls() -> tuple[Control, ...]:
    """One row per plant knob that the browser shows (plant.knobs.Knobs metadata: gui or choices)."""
    rows = []
    for f in knob_fields():
        m, name = f.metadata, f.name
        if "choices" in m:
            rows.append(Control(name, "Model and plant", m["label"], "dropdown",
                                partial(_set_knob, name), options=tuple(m["choices"]),
                                initial=m["choices"][0]))
        elif "gui" in m:
            lo, hi, step = m["gui"]
            rows.append(Control(name, "Model and plant", m["label"], "number",
                                partial(_set_knob, name), lo=lo, hi=hi, step=step,
                                initial=m.get("initial", 0.0)))  # what the panel shows at start: the knob's off
    return tuple(rows)


GAINS = ("Kp", "Kd", "Ko", "Ka", "alpha")

CONTROLS: tuple[Control, ...] = (
    Control("arm", "Run", "Selected arm", "dropdown", lambda v, arm: cmd.SelectArm(arm_of_choice(v)),
            (arm_choice(0),), initial=arm_choice(0)),  # options: one per arm (Lab)
    Control("controller", "Run", "Controller", "dropdown",
            lambda v, arm: cmd.SetController(controller_number(v), arm=arm), CONTROLLER_CHOICES,
            initial=controller_choice(5)),  # options: the catalog's laws and serve --law's tags
    Control("task", "Run", "Task", "dropdown", lambda v, arm: cmd.SetTask(v), TASK_CHOICES, initial="figure8_slow"),
    Control("preset", "Run", "Preset", "dropdown", lambda v, arm: cmd.SetPreset(v), tuple(PRESETS), initial="ideal"),
    Control("realistic", "Run", "Realistic preset: sarcos", "button", lambda v, arm: cmd.SetPreset("sarcos")),
    _gain("Kp", 0.0, 200.0, 0.5, folder="Run"),
    _gain("Kd", 0.0, 50.0, 0.1, folder="Run"),
    Control("push", "Run", "Push the elbow (10 N, 0.5 s)", "button", lambda v, arm: cmd.Push(arm=cmd.EVERY_ARM)),
    Control("setting", "Gains", "Gain setting", "dropdown", lambda v, arm: cmd.SetSetting(v, arm=arm),
            ("high", "low"), initial="high"),
    _gain("Ko", 0.0, 2000.0, 5.0),
    _gain("Ka", 0.0, 100.0, 0.5),
    _gain("alpha", 0.0, 50.0, 0.1),
    Control("kqd_scale", "Gains", "Kqd x (scales the null-space damping)", "slider",
            lambda v, arm: cmd.SetGain("Kqd_scale", v, arm=arm), lo=0.0, hi=5.0, step=0.05, initial=1.0),
    Control("run_buttons", "Clock and drags", "Sim", "buttons", _run_button, RUN_BUTTONS),
    Control("speed", "Clock and drags", "Speed (x real time)", "slider", lambda v, arm: cmd.SetSpeed(v), lo=0.1,
            hi=1.0, step=0.05, initial=1.0),
    Control("mirror", "Clock and drags", "A drag pushes every arm", "checkbox", lambda v, arm: cmd.SetMirror(v),
            initial=True),
    Control("drag_k", "Clock and drags", "Drag stiffness [N/m]", "slider", lambda v, arm: cmd.SetDragStiffness(v),
            lo=10.0, hi=2000.0, step=10.0, initial=300.0),
    Control("model", "Model and plant", "Controller's model", "dropdown", lambda v, arm: cmd.SetParams(v), (),
            initial="preset's"),  # options: the robot's sets and serve's files
    Control("c1_reference", "Model and plant", "Controller 1's reference", "dropdown",
            lambda v, arm: cmd.SetC1Reference(v == C1_REFERENCES[1]), C1_REFERENCES, initial=C1_REFERENCES[0]),
    *knob_controls(),
    Control("record", "Recording", "Record (.rrd)", "checkbox", lambda v, arm: cmd.SetRecording(v), initial=True),
    Control("physics_twin", "Physics", "Ghost twin (the elbow plot: its distance from it)", "checkbox",
            lambda v, arm: cmd.ShowPhysics("twin", v), initial=False),
    Control("physics_inertia", "Physics", "Hand's inertia ellipsoid (eq. 50)", "checkbox",
            lambda v, arm: cmd.ShowPhysics("inertia", v), initial=False),
    Control("physics_leak", "Physics", "5's null-space leak (eq. 48)", "checkbox",
            lambda v, arm: cmd.ShowPhysics("leak", v), initial=False),
    Control("course", "Lesson", "Lesson", "dropdown", lambda v, arm: cmd.StartLesson(None if v == NO_LESSON else v),
            (NO_LESSON,), initial=NO_LESSON),  # options: serve's syllabus (lessons.live)
    Control("course_steps", "Lesson", "Step", "buttons", lambda v, arm: cmd.LessonStep(LESSON_STEPS[v]),
            tuple(LESSON_STEPS)),
    Control("course_run", "Lesson", "Run the step", "button", lambda v, arm: cmd.RunStep()),  # held: the class votes
)
BY_KEY = {c.key: c for c in CONTROLS}


def with_options(control: Control, options) -> Control:
    """The control with its options set where they are known only at start (the arm and model menus)."""
    return replace(control, options=tuple(options))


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
    return True, value, ""  # a button: a press
