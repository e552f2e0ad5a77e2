"""The lab's commands: one frozen dataclass each, the only thing the GUI (viser's callback threads) hands the
simulation thread, through the Lab's mailbox.

Each command declares where it acts (`scope`):
    "lab"       the lab itself: its clock, the selection, the mirror, drags, recording
    "arms"      every arm in the same tick, so at the same sim instant: the task, the plant, the scripted push
    "selected"  the selected arm only: its controller, gain setting and gains
how a flood of it is coalesced within a tick (`coalesce_key`: of the commands with one key only the last
counts), and whether it rebuilds the plant (`rebuilds`: at most one rebuild per REBUILD_INTERVAL, a burst kept as
its last command per `rebuild_key`). `apply(target)` acts on an Arm (scopes "arms", "selected") or the Lab
("lab"); it raises ValueError for a value the lab cannot take, which the lab shows as a refusal. Values have
passed the gate's check already (controls.check); what is checked here is what only the lab knows.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .mailbox import Mailbox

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

    def apply(self, arm) -> None:
        arm.set_controller(self.controller)


@dataclass(frozen=True)
class SetSetting(Command):
    """The paper's high or low gains (Section 6.1)."""
    setting: str
    scope: ClassVar[str] = "selected"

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

    def apply(self, arm) -> None:
        arm.set_task(self.task)


@dataclass(frozen=True)
class Push(Command):
    """The scripted elbow push (studies.push.PUSH), from now."""
    scope: ClassVar[str] = "arms"

    def apply(self, arm) -> None:
        arm.push()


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


COMMANDS = (SetController, SetSetting, SetGain, SetTask, Push, SetDragStiffness, SetPreset, SetParams, SetKnob,
            Reset, SetSpeed, Pause, SetRecording, SelectArm, SetMirror, DragStart, DragUpdate, DragEnd, ClientJoined)


class Intake:
    """The mailbox (any thread posts) and what a tick takes from it (the simulation thread): floods coalesced to
    their last value, and rebuilds at most one per REBUILD_INTERVAL, a burst kept as its last command per rebuild
    key (in the order of arrival) until the interval has passed; a recording toggle goes before a rebuild."""

    def __init__(self):
        self.mailbox = Mailbox()
        self.pending: dict = {}  # rebuild key -> its latest command, waiting for REBUILD_INTERVAL
        self._last_rebuild = -1e9

    def post(self, cmd: Command) -> None:
        self.mailbox.post(cmd)

    def due(self, now: float) -> list[Command]:
        cmds = self.mailbox.drain()
        last = {c.coalesce_key(): i for i, c in enumerate(cmds) if c.coalesce_key() is not None}
        due = []
        for i, cmd in enumerate(cmds):
            key = cmd.coalesce_key()
            if key is not None and last[key] != i:
                continue
            if cmd.rebuilds:
                self.pending.pop(cmd.rebuild_key(), None)
                self.pending[cmd.rebuild_key()] = cmd
            else:
                due.append(cmd)
        if self.pending and now - self._last_rebuild >= REBUILD_INTERVAL:
            pending, self.pending = list(self.pending.values()), {}
            pending.sort(key=lambda c: not isinstance(c, SetRecording))
            due.extend(pending)
            self._last_rebuild = now
        return due
