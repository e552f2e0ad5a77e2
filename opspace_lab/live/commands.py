"""The lab's commands: one frozen dataclass each, the only thing the GUI (viser's callback threads), a lesson or a
script hands the simulation thread, through the Lab's mailbox.

Every command names what it acts on, by its type:
    LabCommand       the lab itself: its clock, the panel's selection, the mirror, drags, recording, the lesson
    EveryArmCommand  every arm in the same tick, so at the same sim instant: the task, the plant, a reset (a
                     rebuild starts the arm over at t = 0: one arm alone would leave the shared clock)
    ArmCommand       the arm named by its `arm` field: an index 0..N-1, or EVERY_ARM; the controller, gain setting,
                     gains, the scripted push. The page resolves its "selected arm" into that index when it builds
                     the command (server.app): the lab never guesses which arm a command meant.
how a flood of it is coalesced within a tick (`coalesce_key`: of the commands with one key only the last
counts), and whether it rebuilds the plant (`rebuilds`) or ends the recording segment (`ends_segment`: a
controller, gain-setting or task switch): either waits for the Intake (intake.py), at most one batch per
REBUILD_INTERVAL, a burst kept as its last command per `rebuild_key`. `apply` acts on the Lab (LabCommand) or on
one Arm; it raises ValueError for a value the lab cannot take, which the lab shows as a refusal. Values have
passed the gate's check already (server.controls.check); what is checked here is what only the lab knows.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, ClassVar, Final, Literal

import numpy as np

if TYPE_CHECKING:  # for the type checker only (a type-only import is no import circle: tests/test_layout.py)
    from ..plant.presets import PushReplay
    from .arm import Arm
    from .lab import Lab

REBUILD_INTERVAL = 0.5  # [s] of wall time between two rebuilds (reset, plant change, recording on or off) at most
MAX_DRAG_REACH = 5.0  # [m] from the base: a drag point or pointer beyond it is refused
EVERY_ARM: Final = "all"  # an ArmCommand's arm: every arm of the lab, in the same tick
ArmIndex = int | Literal["all"]


def drag_point_ok(v: object) -> bool:
    """A drag point or pointer: three finite numbers (no strings, no bools) within MAX_DRAG_REACH of the base."""
    try:
        a = np.asarray(v)
    except (TypeError, ValueError):
        return False
    return (a.shape == (3,) and a.dtype.kind in "iuf" and bool(np.all(np.isfinite(a)))
            and float(np.abs(a).max()) <= MAX_DRAG_REACH)


def arm_index(arm: object, n: int) -> int:
    """An arm's index checked against a lab of n arms (a bool is no index)."""
    if isinstance(arm, bool) or not isinstance(arm, int) or not 0 <= arm < n:
        raise ValueError(f"arm {arm!r}: allowed 0 to {n - 1}")
    return arm


@dataclass(frozen=True)
class Command:
    """What every command declares; its subclasses say what it acts on (LabCommand, EveryArmCommand, ArmCommand)."""

    rebuilds: ClassVar[bool] = False
    ends_segment: ClassVar[bool] = False  # a bumpless change that starts a new recording segment
    coalesces: ClassVar[bool] = False  # a flood within one tick counts as its last

    def coalesce_key(self) -> tuple | None:
        return (type(self),) if self.coalesces else None

    def rebuild_key(self) -> tuple:
        return (type(self),)

    def act(self, lab: Lab) -> None:
        """Apply the command to what it names (the dispatcher's one call: Lab.dispatch)."""
        raise NotImplementedError


@dataclass(frozen=True)
class LabCommand(Command):
    def act(self, lab: Lab) -> None:
        self.apply(lab)

    def apply(self, lab: Lab) -> None:
        raise NotImplementedError


@dataclass(frozen=True)
class EveryArmCommand(Command):
    def act(self, lab: Lab) -> None:
        for a in lab.arms:
            self.apply(a)

    def apply(self, arm: Arm) -> None:
        raise NotImplementedError


@dataclass(frozen=True)
class ArmCommand(Command):
    arm: ArmIndex = field(kw_only=True)  # 0-based index in the lab's row, or EVERY_ARM

    def targets(self, arms: Sequence[Arm]) -> Sequence[Arm]:
        """The arms this command names (ValueError: no such arm)."""
        return arms if self.arm == EVERY_ARM else (arms[arm_index(self.arm, len(arms))],)

    def coalesce_key(self) -> tuple | None:
        return (type(self), self.arm) if self.coalesces else None

    def rebuild_key(self) -> tuple:
        return (type(self), self.arm)

    def act(self, lab: Lab) -> None:
        for a in self.targets(lab.arms):
            self.apply(a)

    def apply(self, arm: Arm) -> None:
        raise NotImplementedError


# -- one arm, or every arm: ArmCommand ----------------------------------------------------------------------------
@dataclass(frozen=True)
class SetController(ArmCommand):
    """Switch to controller 1-8 (or a law `serve --law` loaded, by its tag), bumpless, from the paper's gains of
    the new controller."""
    controller: int | str
    ends_segment: ClassVar[bool] = True

    def apply(self, arm: Arm) -> None:
        arm.set_controller(self.controller)


@dataclass(frozen=True)
class SetSetting(ArmCommand):
    """The paper's high or low gains (Section 6.1)."""
    setting: str
    ends_segment: ClassVar[bool] = True

    def apply(self, arm: Arm) -> None:
        arm.set_setting(self.setting)


@dataclass(frozen=True)
class SetGain(ArmCommand):
    """One gain on top of the paper's (Kqd_scale scales the paper's Kqd)."""
    name: str
    value: float

    def coalesce_key(self) -> tuple:
        return (SetGain, self.arm, self.name)

    def apply(self, arm: Arm) -> None:
        arm.set_gain(self.name, self.value)


@dataclass(frozen=True)
class Push(ArmCommand):
    """The scripted elbow push (plant.presets.PUSH), from now."""

    def apply(self, arm: Arm) -> None:
        arm.push()


@dataclass(frozen=True)
class ReplayPushes(ArmCommand):
    """Recorded pushes and drags applied again from now (plant.presets.PushReplay, its times in the run's sim
    time): the same forces at the same points of the same links (a lesson's replayed drag)."""
    replay: PushReplay

    def apply(self, arm: Arm) -> None:
        arm.runner.replay = self.replay
        arm.event(f"replay of {self.replay.source}: {len(self.replay.t)} rows from t = {self.replay.t[0]:.3f} s")


# -- every arm at once: EveryArmCommand ---------------------------------------------------------------------------
@dataclass(frozen=True)
class SetTask(EveryArmCommand):
    task: str
    ends_segment: ClassVar[bool] = True

    def apply(self, arm: Arm) -> None:
        arm.set_task(self.task)


@dataclass(frozen=True)
class SetDragStiffness(EveryArmCommand):
    stiffness: float  # [N/m]
    coalesces: ClassVar[bool] = True

    def apply(self, arm: Arm) -> None:
        arm.settings.drag_stiffness = float(self.stiffness)


@dataclass(frozen=True)
class SetPreset(EveryArmCommand):
    preset: str
    rebuilds: ClassVar[bool] = True

    def apply(self, arm: Arm) -> None:
        arm.rebuild(f"preset -> {self.preset}", preset=self.preset)


@dataclass(frozen=True)
class SetParams(EveryArmCommand):
    """The controller's model: a parameter set or file offered by the server (None: the preset's)."""
    params: str | None
    rebuilds: ClassVar[bool] = True

    def apply(self, arm: Arm) -> None:
        params = None if self.params in (None, "preset's") else self.params
        arm.rebuild(f"params -> {self.params}", params=params)


@dataclass(frozen=True)
class SetKnob(EveryArmCommand):
    """One plant knob (plant.knobs.Knobs) on top of the preset."""
    name: str
    value: object
    rebuilds: ClassVar[bool] = True

    def rebuild_key(self) -> tuple:
        return (SetKnob, self.name)

    def apply(self, arm: Arm) -> None:
        arm.rebuild(f"knob -> {self.name} {self.value}", knob=(self.name, self.value))


@dataclass(frozen=True)
class SetC1Reference(EveryArmCommand):
    """Controller 1's reference: eq. (13) as printed (False), or anchored at the measured q every tick as SL's
    2019 Panda port of the comparison task does (impedance_test_task.c; docs/family.md)."""
    anchored: bool
    rebuilds: ClassVar[bool] = True

    def apply(self, arm: Arm) -> None:
        arm.rebuild(f"controller 1's reference -> {'anchored' if self.anchored else 'printed'}",
                    c1_anchored=bool(self.anchored))


@dataclass(frozen=True)
class Reset(EveryArmCommand):
    """Every arm starts over at the default posture, at t = 0."""
    rebuilds: ClassVar[bool] = True

    def apply(self, arm: Arm) -> None:
        arm.rebuild("reset")


# -- the lab: LabCommand ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SetSpeed(LabCommand):
    """The real-time factor asked for (slow motion below 1)."""
    speed: float
    coalesces: ClassVar[bool] = True

    def apply(self, lab: Lab) -> None:
        lab.set_speed(float(self.speed))


@dataclass(frozen=True)
class Pause(LabCommand):
    paused: bool
    coalesces: ClassVar[bool] = True

    def apply(self, lab: Lab) -> None:
        lab.set_paused(bool(self.paused))


@dataclass(frozen=True)
class SetRecording(LabCommand):
    """Recording on or off (a toggle is applied before a rebuild of the same burst)."""
    on: bool
    rebuilds: ClassVar[bool] = True

    def apply(self, lab: Lab) -> None:
        lab.set_recording(bool(self.on))


@dataclass(frozen=True)
class SelectArm(LabCommand):
    """The arm the panel shows (0-based): its controller, gains and recording, on every page. It routes no
    command: the page names that arm in each ArmCommand it builds."""
    arm: int

    def apply(self, lab: Lab) -> None:
        lab.select(self.arm)


@dataclass(frozen=True)
class SetMirror(LabCommand):
    """Whether a drag on one arm pushes every arm alike."""
    on: bool

    def apply(self, lab: Lab) -> None:
        lab.drags.mirror = bool(self.on)


@dataclass(frozen=True)
class DragStart(LabCommand):
    """A browser grabbed `body` of arm `arm` at `grab` with its pointer at `pointer` (in the arm's own frame)."""
    client: int
    body: str
    grab: tuple
    pointer: tuple
    arm: int

    def apply(self, lab: Lab) -> None:
        lab.drags.start(self.client, self.body, self.grab, self.pointer, self.arm)


@dataclass(frozen=True)
class DragUpdate(LabCommand):
    client: int
    pointer: tuple

    def coalesce_key(self) -> tuple:
        return (DragUpdate, self.client)

    def apply(self, lab: Lab) -> None:
        lab.drags.update(self.client, self.pointer)


@dataclass(frozen=True)
class DragEnd(LabCommand):
    client: int
    why: str = "released"

    def apply(self, lab: Lab) -> None:
        lab.drags.end(self.client, self.why)


@dataclass(frozen=True)
class ClientJoined(LabCommand):
    """A browser connected: its first scene is a burst, so the lab's clock is not slowed for a while."""

    def apply(self, lab: Lab) -> None:
        lab.pacing.client_joined(lab.clock())


def ClientGone(client: int) -> DragEnd:  # noqa: N802 (a command's name)
    """A browser disconnected: its drag ends."""
    return DragEnd(client, "client disconnected")


@dataclass(frozen=True)
class StartLesson(LabCommand):
    """Teach a lesson of the lab's syllabus (serve's lesson menu) from its first step; None: end the lesson (the
    arms go on as they are)."""
    name: str | None
    rebuilds: ClassVar[bool] = True

    def apply(self, lab: Lab) -> None:
        if self.name is None:
            lab.course, lab.schedule, lab.session.step = None, [], {}
            return
        if self.name not in lab.syllabus:
            raise ValueError(f"lesson {self.name!r}: allowed {', '.join(lab.syllabus) or 'none (no syllabus)'}")
        lab.course = lab.syllabus[self.name]
        lab.course.enter(lab, 0)


@dataclass(frozen=True)
class LessonStep(LabCommand):
    """The lesson's next (+1) or previous (-1) step, or the same step again from its start (0)."""
    delta: int
    rebuilds: ClassVar[bool] = True

    def apply(self, lab: Lab) -> None:
        if lab.course is None:
            raise ValueError("no lesson is taught: choose one in the Lesson menu")
        lab.course.go(lab, self.delta)


@dataclass(frozen=True)
class ShowPhysics(LabCommand):
    """One physics view on or off on every arm (live/physics.py Shown): "twin" (a ghost twin per arm; the elbow
    plot then shows the elbow's distance from it), "inertia" (the hand's task-space inertia, eq. (50)) or "leak"
    (controller 5's null-space leak into the task, eq. (48))."""
    what: str
    on: bool

    def coalesce_key(self) -> tuple:
        return (ShowPhysics, self.what)

    def apply(self, lab: Lab) -> None:
        lab.shown.set(self.what, self.on)
        for a in lab.arms:
            a.shown_changed()


@dataclass(frozen=True)
class RunStep(LabCommand):
    """Run the lesson's step held at its start (lessons.live.Course.run): the class has voted."""

    def apply(self, lab: Lab) -> None:
        if lab.course is None:
            raise ValueError("no lesson is taught: choose one in the Lesson menu")
        lab.course.run(lab)


MAX_NOTE = 2000  # [characters] of one note for the recordings


@dataclass(frozen=True)
class Note(LabCommand):
    """A line for every arm's recording segment, in its events at the lab's sim time now (a vote's question, its
    tally and the measured answer: server.vote)."""
    text: str

    def apply(self, lab: Lab) -> None:
        text = " ".join(str(self.text).split())[:MAX_NOTE]
        for a in lab.arms:
            a.event(text)


COMMANDS = (SetController, SetSetting, SetGain, Push, ReplayPushes, SetTask, SetDragStiffness, SetPreset, SetParams,
            SetKnob, SetC1Reference, Reset, SetSpeed, Pause, SetRecording, SelectArm, SetMirror, DragStart,
            DragUpdate, DragEnd, ClientJoined, StartLesson, LessonStep, ShowPhysics, RunStep, Note)
KINDS = (LabCommand, EveryArmCommand, ArmCommand)  # what a command acts on: each command is one of them
