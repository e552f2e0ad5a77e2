"""The lab's commands: one frozen dataclass each, the only thing the GUI (viser's callback threads) hands the
simulation thread, through the Lab's mailbox.

Each command declares where it acts (`scope`):
    "lab"       the lab itself: its clock, the selection, the mirror, drags, recording
    "arms"      every arm in the same tick, so at the same sim instant: the task, the plant, the scripted push
    "selected"  the selected arm only: its controller, gain setting and gains
how a flood of it is coalesced within a tick (`coalesce_key`: of the commands with one key only the last
counts), and whether it rebuilds the plant (`rebuilds`) or ends the recording segment (`ends_segment`: a
controller, gain-setting or task switch): either waits for the Intake (intake.py), at most one batch per
REBUILD_INTERVAL, a burst kept as its last command per `rebuild_key`. `apply(target)` acts on an Arm (scopes "arms", "selected") or the Lab
("lab"); it raises ValueError for a value the lab cannot take, which the lab shows as a refusal. Values have
passed the gate's check already (controls.check); what is checked here is what only the lab knows.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

REBUILD_INTERVAL = 0.5  # [s] of wall time between two rebuilds (reset, plant change, recording on or off) at most
MAX_DRAG_REACH = 5.0  # [m] from the base: a drag point or pointer beyond it is refused


def drag_point_ok(v) -> bool:
    """A drag point or pointer: three finite numbers (no strings, no bools) within MAX_DRAG_REACH of the base."""
    try:
        a = np.asarray(v)
    except (TypeError, ValueError):
        return False
    return (a.shape == (3,) and a.dtype.kind in "iuf" and bool(np.all(np.isfinite(a)))
            and float(np.abs(a).max()) <= MAX_DRAG_REACH)


@dataclass(frozen=True)
class Command:
    scope: ClassVar[str] = "lab"
    rebuilds: ClassVar[bool] = False
    ends_segment: ClassVar[bool] = False  # a bumpless change that starts a new recording segment
    coalesces: ClassVar[bool] = False  # a flood within one tick counts as its last

    def coalesce_key(self) -> tuple | None:
        return (type(self),) if self.coalesces else None

    def rebuild_key(self) -> tuple:
        return (type(self),)

    def apply(self, target) -> None:
        raise NotImplementedError


# -- the selected arm ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SetController(Command):
    """Switch to controller 1-8 (or a law `serve --law` loaded, by its tag), bumpless, from the paper's gains of
    the new controller."""
    controller: int | str
    scope: ClassVar[str] = "selected"
    ends_segment: ClassVar[bool] = True

    def apply(self, arm) -> None:
        arm.set_controller(self.controller)


@dataclass(frozen=True)
class SetSetting(Command):
    """The paper's high or low gains (Section 6.1)."""
    setting: str
    scope: ClassVar[str] = "selected"
    ends_segment: ClassVar[bool] = True

    def apply(self, arm) -> None:
        arm.set_setting(self.setting)


@dataclass(frozen=True)
class SetGain(Command):
    """One gain on top of the paper's (Kqd_scale scales the paper's Kqd)."""
    name: str
    value: float
    scope: ClassVar[str] = "selected"

    def coalesce_key(self) -> tuple:
        return (SetGain, self.name)

    def apply(self, arm) -> None:
        arm.set_gain(self.name, self.value)


# -- every arm ----------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SetTask(Command):
    task: str
    scope: ClassVar[str] = "arms"
    ends_segment: ClassVar[bool] = True

    def apply(self, arm) -> None:
        arm.set_task(self.task)


@dataclass(frozen=True)
class Push(Command):
    """The scripted elbow push (studies.push.PUSH), from now."""
    scope: ClassVar[str] = "arms"

    def apply(self, arm) -> None:
        arm.push()


@dataclass(frozen=True)
class ReplayPushes(Command):
    """Recorded pushes and drags applied again from now (plant.presets.PushReplay, its times in the run's sim
    time): the same forces at the same points of the same links (a lesson's replayed drag)."""
    replay: object
    scope: ClassVar[str] = "arms"

    def apply(self, arm) -> None:
        arm.runner.replay = self.replay
        arm.event(f"replay of {self.replay.source}: {len(self.replay.t)} rows from t = {self.replay.t[0]:.3f} s")


@dataclass(frozen=True)
class SetDragStiffness(Command):
    stiffness: float  # [N/m]
    scope: ClassVar[str] = "arms"
    coalesces: ClassVar[bool] = True

    def apply(self, arm) -> None:
        arm.settings.drag_stiffness = float(self.stiffness)


@dataclass(frozen=True)
class SetPreset(Command):
    preset: str
    scope: ClassVar[str] = "arms"
    rebuilds: ClassVar[bool] = True

    def apply(self, arm) -> None:
        arm.rebuild(f"preset -> {self.preset}", preset=self.preset)


@dataclass(frozen=True)
class SetParams(Command):
    """The controller's model: a parameter set or file offered by the server (None: the preset's)."""
    params: str | None
    scope: ClassVar[str] = "arms"
    rebuilds: ClassVar[bool] = True

    def apply(self, arm) -> None:
        params = None if self.params in (None, "preset's") else self.params
        arm.rebuild(f"params -> {self.params}", params=params)


@dataclass(frozen=True)
class SetKnob(Command):
    """One plant knob (plant.knobs.Knobs) on top of the preset."""
    name: str
    value: object
    scope: ClassVar[str] = "arms"
    rebuilds: ClassVar[bool] = True

    def rebuild_key(self) -> tuple:
        return (SetKnob, self.name)

    def apply(self, arm) -> None:
        arm.rebuild(f"knob -> {self.name} {self.value}", knob=(self.name, self.value))


@dataclass(frozen=True)
class SetC1Reference(Command):
    """Controller 1's reference: eq. (13) as printed (False), or anchored at the measured q every tick as SL's
    2019 Panda port of the comparison task does (impedance_test_task.c; docs/family.md)."""
    anchored: bool
    scope: ClassVar[str] = "arms"
    rebuilds: ClassVar[bool] = True

    def apply(self, arm) -> None:
        arm.rebuild(f"controller 1's reference -> {'anchored' if self.anchored else 'printed'}",
                    c1_anchored=bool(self.anchored))


@dataclass(frozen=True)
class Reset(Command):
    """Every arm starts over at the default posture, at t = 0."""
    scope: ClassVar[str] = "arms"
    rebuilds: ClassVar[bool] = True

    def apply(self, arm) -> None:
        arm.rebuild("reset")


# -- the lab ------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SetSpeed(Command):
    """The real-time factor asked for (slow motion below 1)."""
    speed: float
    coalesces: ClassVar[bool] = True

    def apply(self, lab) -> None:
        lab.set_speed(float(self.speed))


@dataclass(frozen=True)
class Pause(Command):
    paused: bool
    coalesces: ClassVar[bool] = True

    def apply(self, lab) -> None:
        lab.set_paused(bool(self.paused))


@dataclass(frozen=True)
class SetRecording(Command):
    """Recording on or off (a toggle is applied before a rebuild of the same burst)."""
    on: bool
    rebuilds: ClassVar[bool] = True

    def apply(self, lab) -> None:
        lab.set_recording(bool(self.on))


@dataclass(frozen=True)
class SelectArm(Command):
    """Which arm the controller and gains act on (0-based)."""
    arm: int

    def apply(self, lab) -> None:
        lab.select(self.arm)


@dataclass(frozen=True)
class SetMirror(Command):
    """Whether a drag on one arm pushes every arm alike."""
    on: bool

    def apply(self, lab) -> None:
        lab.drags.mirror = bool(self.on)


@dataclass(frozen=True)
class DragStart(Command):
    """A browser grabbed `body` of arm `arm` at `grab` with its pointer at `pointer` (in the arm's own frame)."""
    client: int
    body: str
    grab: tuple
    pointer: tuple
    arm: int = 0

    def apply(self, lab) -> None:
        lab.drags.start(self.client, self.body, self.grab, self.pointer, self.arm)


@dataclass(frozen=True)
class DragUpdate(Command):
    client: int
    pointer: tuple

    def coalesce_key(self) -> tuple:
        return (DragUpdate, self.client)

    def apply(self, lab) -> None:
        lab.drags.update(self.client, self.pointer)


@dataclass(frozen=True)
class DragEnd(Command):
    client: int
    why: str = "released"

    def apply(self, lab) -> None:
        lab.drags.end(self.client, self.why)


@dataclass(frozen=True)
class ClientJoined(Command):
    """A browser connected: its first scene is a burst, so the lab's clock is not slowed for a while."""

    def apply(self, lab) -> None:
        lab.pacing.client_joined(lab.clock())


def ClientGone(client: int) -> DragEnd:  # noqa: N802 (a command's name)
    """A browser disconnected: its drag ends."""
    return DragEnd(client, "client disconnected")


@dataclass(frozen=True)
class StartLesson(Command):
    """Teach a lesson of the lab's syllabus (serve's lesson menu) from its first step; None: end the lesson (the
    arms go on as they are)."""
    name: str | None
    rebuilds: ClassVar[bool] = True

    def apply(self, lab) -> None:
        if self.name is None:
            lab.course, lab.schedule, lab.session.step = None, [], {}
            return
        if self.name not in lab.syllabus:
            raise ValueError(f"lesson {self.name!r}: allowed {', '.join(lab.syllabus) or 'none (no syllabus)'}")
        lab.course = lab.syllabus[self.name]
        lab.course.enter(lab, 0)


@dataclass(frozen=True)
class LessonStep(Command):
    """The lesson's next (+1) or previous (-1) step, or the same step again from its start (0)."""
    delta: int
    rebuilds: ClassVar[bool] = True

    def apply(self, lab) -> None:
        if lab.course is None:
            raise ValueError("no lesson is taught: choose one in the Lesson menu")
        lab.course.go(lab, self.delta)


@dataclass(frozen=True)
class OnArm(Command):
    """A selected-arm command the Intake held back (intake.py), bound to the arm selected when it came."""
    command: Command
    arm: int

    def rebuild_key(self) -> tuple:
        return (*self.command.rebuild_key(), self.arm)

    def apply(self, lab) -> None:
        if not 0 <= self.arm < len(lab.arms):
            raise ValueError(f"arm {self.arm!r}: allowed 0 to {len(lab.arms) - 1}")
        self.command.apply(lab.arms[self.arm])


COMMANDS = (SetController, SetSetting, SetGain, SetTask, Push, ReplayPushes, SetDragStiffness, SetPreset, SetParams, SetKnob,
            SetC1Reference,
            Reset, SetSpeed, Pause, SetRecording, SelectArm, SetMirror, DragStart, DragUpdate, DragEnd, ClientJoined,
            StartLesson, LessonStep, OnArm)
