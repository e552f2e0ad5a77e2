"""What the panel says, as pure functions of the lab's snapshot: the preset that runs and what a class should see
under it, the gains' units for the selected controller, the leaderboard in the arms' colours, the lesson's
step (its question, what to look at, what the class should see), and the styles that keep the plots and the
demo's controls on one 1366x768 screen and viser's software-rendering note off the arms' labels. app.py puts them
on the page (add_control: a row's widget)."""

from __future__ import annotations

import html
from typing import Any

from ..control.external import display, is_law
from ..live.status import CourseStatus
from .plots import series_color
from .pointer import DEFAULT_STIFFNESS, N_PER_PX

REALISTIC = "sarcos"  # the realistic preset the page offers in one click (plant.presets)
WATCHING = "You are watching: the instructor drives the lab."  # instructor.Instructor's note, with a refusal
INTRO = ("**opspace-lab**: Nakanishi et al. (IJRR 2008) on the Sarcos Master Arm. **Drag a link of an arm** (its "
         f"coloured parts; the grey pedestal is fixed) to push it: a pixel of drag pulls {N_PER_PX:.1f} N at "
         f"{DEFAULT_STIFFNESS:g} N/m, 50 px the 10 N of *Push the elbow*. Scene: *grey band* the desired path, "
         "*orange* the hand's trace (last 8 s), *green ball* the target, *red arrow* a push.")
EXPECT = {  # docs/results.md (the tables) and docs/lab.md (the Kp runs: run_experiment, figure8_slow, seed 0)
    "ideal": ("**Preset `ideal`**: the controllers' model is the plant itself. As the paper says of its simulator, "
              "every controller does excellently (about 0.05 mm on the slow figure 8) and the gains barely matter "
              "(Kp 50 -> 10 under 6: 0.06 -> 0.14 mm); 5 ranks last (1.7 mm) by its range/null-space interference, "
              f"eq. (48). What the robot adds: the realistic preset, **{REALISTIC}** (the button above)."),
    "sarcos": ("**Preset `sarcos`**: SL's identified model of the arm, friction, sensor noise, 540 Hz with a tick "
               "of delay, a 1 ms actuator lag. Errors of 4-6 mm on the slow figure 8, and the gains show (Kp 50 -> "
               "10 under 6: 5.6 -> 21.7 mm). The simulator's view: Preset `ideal`."),
    "sarcos_fit": ("**Preset `sarcos_fit`**: `sarcos` with a fitted wrist torque bias (docs/results.md): errors of "
                   "several mm, and the gains show."),
}
# The plots' legends in a grid and smaller type, the folders' rows closer: the plots and the demo's controls
# (controller, task, preset, gains, push) on one 1366x768 screen with eight arms. viser 1.1.1's note on a page
# without a GPU (client/src/BrowserWarning.tsx: a Mantine notification of id "webgl-software-rendering", shown
# top-left over arm 1's label on every load, never closing itself) is moved to the view's bottom-left corner, right
# of the axes' gizmo, as its title alone on one line (SOFTWARE_NOTE: under the arms' labels in every layout); the
# other notifications (a watcher's refusal, 10 s: it sat top-left over arm 1's label) just above it.
SOFTWARE_NOTE = "webgl-software-rendering"
PANEL_CSS = (f"<style>#{SOFTWARE_NOTE} {{ position: fixed; left: 72px; bottom: 8px; width: 19em; "
             "padding-top: 4px; padding-bottom: 4px; } "
             ".mantine-Notifications-root { top: auto !important; bottom: 44px !important; } "
             f"#{SOFTWARE_NOTE} .mantine-Notification-description {{ display: none; }} "
             ".uplot .u-title { font-size: 13px; } "
             ".uplot .u-legend { font-size: 12px; line-height: 1.15; } "
             ".uplot .u-legend.u-inline tr { margin-right: 5px; } "
             ".uplot .u-legend th, .uplot .u-legend td { padding: 0 1px; } "
             ".uplot .u-legend th { font-weight: 400; } "
             ".uplot .u-legend .u-marker { width: 0.7em; height: 0.7em; margin-right: 2px; } </style>")
_PER_SECOND = "1/s"


def expectation(preset: str) -> str:
    """Which preset runs and what the class should expect from it."""
    return EXPECT.get(preset, f"**Preset `{preset}`**.")


def gain_label(name: str, controller) -> str:
    """A gain slider's label with its unit under `controller` (docs/controllers.md's table): the velocity-based
    1-2 take Kp and Ko in 1/s, the others in 1/s^2; alpha is 1/s (1-3), 1/s^2 (4, 8) or N m/rad (5-7); the
    damping gains Kd, Ka are 1/s."""
    c = 0 if is_law(controller) else int(controller)  # 0: an own law (its units are its own)
    if name in ("Kp", "Ko"):
        unit = _PER_SECOND if c in (1, 2) else "1/s²"
    elif name in ("Kd", "Ka"):
        unit = _PER_SECOND
    else:
        unit = {1: _PER_SECOND, 2: _PER_SECOND, 3: _PER_SECOND, 4: "1/s²", 8: "1/s²"}.get(c, "N m/rad")
    return f"{name} [{unit}]"


def leaderboard(rows) -> str:
    """HTML: (arm, controller, RMS [m] or None) best first, each row in its controller's colour."""
    cells = []
    for _, c, rms in rows:
        r, g, b = series_color(c)
        value = "-" if rms is None else f"{1000 * rms:.2f}"
        name = html.escape(display(c).replace("_", " "))
        cells.append(f'<tr><td style="color:rgb({r},{g},{b});font-weight:700">&#9632; {name}</td>'
                     f'<td style="text-align:right">{value}</td></tr>')
    return ('<div style="font-size:13px"><b>Leaderboard</b>: RMS hand error [mm] over the last whole task cycle'
            '<table style="width:100%">' + "".join(cells) + "</table></div>")


STATES = {"waiting": "held at its start: predict, then the instructor presses *Run the step*",
          "running": "running", "ran": "ran: held at its end"}  # a lesson step's state (lessons.live.Course)


def course_card(course: CourseStatus | None) -> str:
    """The step of the lesson being taught (lessons.live.Course.status), for every page; "" without a lesson."""
    if not course:
        return ""
    claims = "".join(f"\n- {c}" for c in course.claims) if course.state != "waiting" else (
        "\n- (shown once the step runs: the class predicts first)")
    actions = "; ".join(f"{what} at {at:g} s" for at, what in course.actions)
    return (f"**Lesson: {course.title}** ({course.section}), step {course.step} of {course.steps}: "
            f"*{course.step_title}*  \n**Question:** {course.question}  \n**Look at:** {course.look_at}"
            + (f"  \n**Scheduled:** {actions}" if actions else "")
            + f"  \n**Now:** {STATES.get(course.state, course.state)}"
            + f"\n\n**What the class should see** (`opspace-lab lesson run {course.lesson}` measures it):"
            + claims)


class Handles:
    """The control handles the app reads itself, by the key of their row in controls.CONTROLS (viser's handles:
    set by LabApp._folder)."""

    arm: Any  # the arm menu (viser's dropdown handle), and the controls below (viser's handles)
    controller: Any
    task: Any
    setting: Any
    preset: Any
    speed: Any
    record: Any
    course: Any
    mirror: Any
    kqd_scale: Any
    realistic: Any


def add_control(gui, c, value):
    """A control row's widget on the page (controls.Control), at `value`."""
    if c.kind == "dropdown":
        return gui.add_dropdown(c.label, c.options, initial_value=value)
    if c.kind == "slider":
        return gui.add_slider(c.label, c.lo, c.hi, c.step, value)
    if c.kind == "number":
        return gui.add_number(c.label, value, min=c.lo, max=c.hi, step=c.step)
    if c.kind == "checkbox":
        return gui.add_checkbox(c.label, bool(value))
    if c.kind == "buttons":
        return gui.add_button_group(c.label, c.options)
    return gui.add_button(c.label)
