"""What the lab publishes to its readers (the page, the lessons, scripts): frozen copies made in the simulation
thread, typed, so that a reader never touches a run and a misspelt field is an error, not a missing key.

    LabSnapshot   the lab at one instant: its status and every arm's Snapshot
    LabStatus     the clock, the pacing, the panel's selection, notices, the leaderboard, the lesson taught
    Snapshot      one arm as the page draws it (poses, target, push, trace, plots' history) and its ArmStatus
    ArmStatus     one arm's settings and state: controller, task, preset, gains, recording, divergence runs
    CourseStatus  the step of the lesson being taught (lessons.live.Course.status); Teaching: what such a course
                  offers the lab
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np

from .scoring import History

if TYPE_CHECKING:  # for the type checker only
    from .lab import Lab

Controller = int | str  # a built-in law's number, or a loaded law's tag "law:ClassName" (laws.LawTable)


@dataclass(frozen=True)
class ArmStatus:
    controller: Controller
    label: str  # the controller's short name, as the arm's label shows it
    lesson: str  # the controller's lesson (markdown) for the panel
    task: str
    preset: str
    setting: str  # the paper's "high" or "low" gains (Section 6.1)
    recording: str | None  # the segment being written, None: not recording
    orientation: bool  # the task controls orientation too (Section 4)
    dragging: bool
    cycle_rms: float | None  # [m] RMS position error over the last whole task cycle (None: none yet)
    runs: int  # runs since the lab started (a reset, rebuild or divergence starts one)
    saturated: int  # torque-limited steps so far
    far: str | None  # what the label adds where the hand is far from its target (drags.far_text)
    gains: dict[str, float]  # the panel's gains of the running law (Kp, Kd, Ko, Ka, alpha, Kqd_scale)


@dataclass(frozen=True)
class Snapshot:
    """One arm as the page draws it (a copy: observers never touch the run)."""

    t: float  # [s] sim time
    xpos: np.ndarray  # (bodies, 3) in the arm's own frame
    xquat: np.ndarray  # (bodies, 4) w x y z
    hand: np.ndarray  # (3,)
    hand_quat: np.ndarray  # (4,) w x y z
    target: np.ndarray  # (3,)
    target_quat: np.ndarray  # (4,) w x y z
    elbow: np.ndarray  # (3,)
    force: np.ndarray  # (3,) [N] the push or drag acting now
    point: np.ndarray  # (3,) where it acts
    trace: np.ndarray  # (K, 3) recent hand positions
    path: np.ndarray  # (M, 3) the task's desired path
    history: History
    status: ArmStatus
    # the physics views (live/physics.py), each None while its checkbox is off (or where it does not apply)
    twin_xpos: np.ndarray | None = None  # (bodies, 3) the ghost twin's links (live/twin.py), as xpos
    twin_xquat: np.ndarray | None = None  # (bodies, 4) w x y z
    twin_gap: np.ndarray | None = None  # (2, H) sample times [s] and the elbow's distance from the twin's [m]
    inertia: np.ndarray | None = None  # (3,) [kg] the hand's task-space inertia's principal values, eq. (50)
    inertia_axes: np.ndarray | None = None  # (3, 3) their directions as columns (world frame), a rotation
    leak: np.ndarray | None = None  # (3,) [m/s^2] the hand acceleration controller 5's null torque adds, eq. (48)


@dataclass(frozen=True)
class CourseStatus:
    lesson: str  # its name (opspace-lab lesson run NAME)
    title: str
    section: str  # the paper's section and equations
    step: int  # 1-based
    steps: int
    step_title: str
    question: str
    look_at: str
    claims: tuple[str, ...]
    actions: tuple[tuple[float, str], ...]  # (sim time [s], the command's name)
    choices: tuple[str, ...] = ()  # the question's answers, in the order of the page's Predict buttons (A, B, ...)
    state: str = "waiting"  # "waiting" (held at t = 0: the class votes), "running", "ran" (held at its end)
    entry: int = 0  # how many times a step was entered (Back, Again, Next): a new one is a new vote
    answer: str | None = None  # the right choice and what decided it ("B: 4 (...)"), once measured
    duration: float = 0.0  # [s] of sim time the step runs


@dataclass(frozen=True)
class LabStatus:
    t: float  # [s] sim time
    rtf: float  # the real-time factor measured
    speed: float  # the real-time factor asked for
    slowed: bool  # the clock runs slower than asked
    scene_rate: float  # [Hz] the 3D view's rate
    text: str  # the status line
    paused: bool
    selected: int  # the arm the panel shows
    mirror: bool  # a drag pushes every arm alike
    controller: Controller  # the selected arm's
    setting: str  # the selected arm's
    recording: bool  # any arm records
    session_dir: str | None
    messages: tuple[str, ...]  # the latest notices, the newest last
    notice: str | None  # the notice the page shows now (None: none fresh)
    leaderboard: tuple[tuple[int, Controller, float | None], ...]  # (arm, controller, RMS [m]) best first
    course: CourseStatus | None  # the lesson being taught
    generation: int  # the arms' generation: the page draws a new row when it changes
    step: str  # "compiled", or "reference" while the compiled step is built (model.compiled, live/stepping.py)


@dataclass(frozen=True)
class LabSnapshot:
    """What the page shows: every arm's Snapshot and the lab's status (a copy, made in the simulation thread)."""

    t: float
    arms: tuple[Snapshot, ...]
    status: LabStatus


class Teaching(Protocol):
    """A lesson taught on the lab (lessons.live.Course): its steps set the lab; its status is published."""

    def enter(self, lab: Lab, index: int) -> None: ...

    def go(self, lab: Lab, delta: int) -> None: ...

    def run(self, lab: Lab) -> None: ...

    def status(self) -> CourseStatus: ...
