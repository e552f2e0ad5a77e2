"""The live lab: N >= 1 arms on one sim clock, in real time, in the one thread that owns them, fed only through its
mailbox of typed commands (commands.py).

`tick()` drains the mailbox once, applies the commands (floods coalesced, rebuilds at most one per
REBUILD_INTERVAL), then steps every arm as many physics steps as real time asks (Pacing: the clock's speed, the 3D
view's rate); a drag on one arm is mirrored to the others (drags.py). An arm whose law diverges starts over on the
shared clock (Arm.restart_after_divergence). Observers read `snapshot()`, published under a lock. Recording: one
Session (session.py), one segment per arm and setting; the step: compiled, or the reference step (stepping.py).
"""

from __future__ import annotations

import logging
import threading
import time
import traceback
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import replace
from pathlib import Path

from ..control.external import tag_of
from ..control.guest import keep_warm
from ..model.robot import Robot
from ..record.writer import MAX_RECORDING_GB
from ..run.step import Builder
from .arm import Arm, ArmSettings
from .commands import REBUILD_INTERVAL, Command, StartLesson, arm_index
from .drags import Drags
from .intake import Intake
from .laws import MAX_ARMS, LawTable, parse_controllers
from .pacing import Pacing
from .physics import Shown
from .published import Published, lab_snapshot
from .session import Session
from .status import LabSnapshot, Teaching
from .stepping import Stepping

MAX_CATCH_UP = 0.1  # [s] of sim time run in one tick at most; beyond it the lab falls behind and says so
TICK_PERIOD = 0.002  # [s] of wall time: the simulation thread's tick at most this often (the mailbox, then steps)
NOTICE_LIFETIME = 12.0  # [s] of wall time a notice stays on the page
TAU_JUMP_LIMIT = 0.5  # [N m] the most a switch may change the commanded torque from one step to the next

log = logging.getLogger("opspace_lab.live")


class Lab:
    """Thread-safe entry points: `post(command)`, `snapshot()`, `start()`, `stop()`; `tick()` for a caller that
    steps the lab itself in sim time (tests, the static-scene export)."""

    def __init__(self, robot: Robot, controllers=(5,), recordings: str | Path | None = "recordings",
                 clock=time.monotonic, max_recording_gb: float = MAX_RECORDING_GB,
                 settings: ArmSettings | None = None, syllabus: Mapping[str, Teaching] | None = None,
                 lesson: str | None = None, build: Builder | None = None):
        """controllers: one arm per controller, in a row; settings: what every arm starts with (its controller
        from `controllers`); syllabus: name -> the lessons it may teach (lessons.live.Course); lesson: one of
        them to start with (its first step's arms in place of `controllers`, recorded from their start); build:
        the compiled step's build that the arms take over when it is done (stepping.py)."""
        self.robot, self.clock = robot, clock
        self.controllers = parse_controllers(controllers)
        self.laws = LawTable(c for c in self.controllers if not isinstance(c, int))  # serve --law
        for spec in self.laws.specs.values():  # a loaded guest of each law always ready: a switch never waits
            keep_warm(spec, robot.n)
        self.intake = Intake()  # the mailbox, drained once per tick
        self.session = Session(None if recordings is None else Path(recordings), max_recording_gb)
        self.messages: deque = deque(maxlen=5)  # notices for the page, the latest last
        self._notice_at = -1e9
        self.paused, self.shown = False, Shown()  # shown: the physics views, on every arm (live/physics.py)
        self.course: Teaching | None = None  # the lesson taught
        self.syllabus: dict[str, Teaching] = dict(syllabus or {})
        self.schedule: list[tuple[float, Callable[[Lab], None]]] = []  # (sim time, fn(lab)): a lesson's actions
        self.published = Published()  # the snapshots, to the page and every other reader
        self.stepping = Stepping(build)
        self._thread: threading.Thread | None = None
        self._stop, self._realtime = threading.Event(), False  # _realtime: a tick of the lab's own thread
        self.arms: list[Arm] = []
        self._record = recordings is not None
        if lesson is None:
            self._make_arms(self.controllers, settings or ArmSettings(), self._record)
        else:
            StartLesson(lesson).apply(self)
        self._publish()

    def _make_arms(self, controllers, base: ArmSettings, record: bool) -> None:
        """One arm per controller, each from `base` (its controller its own), at t = 0."""
        self.arms = [Arm(self.robot, i, replace(base, controller=tag_of(c), gain_overrides={},
                                                knobs=dict(base.knobs)),
                         self.session, record, self.clock, self.notify, self.laws, self.shown)
                     for i, c in enumerate(controllers)]
        self.controllers, self.selected = tuple(controllers), 0
        self.generation = getattr(self, "generation", 0) + 1  # the page draws these arms anew (app.rearm)
        self.drags = Drags(self.arms)
        self.pacing = Pacing(len(self.arms), self.clock())
        self._reanchor()

    def set_arms(self, controllers, settings: ArmSettings) -> None:
        """Start over with one arm per controller (their number may change: a lesson's step), every arm from
        `settings`, at t = 0; each old arm's segment ends (its guest too), each new one starts its own."""
        controllers = parse_controllers(controllers)
        record = any(a.recording.on for a in self.arms) if self.arms else self._record  # recording as it was
        for a in self.arms:  # their drags end with them (a new Drags)
            a.recording.close("end: the lab's arms were set anew")
            a.close()
        self.schedule = []
        self._make_arms(controllers, settings, record)

    @property
    def arm(self) -> Arm:
        """The selected arm: the one the panel shows (commands name their own arm)."""
        return self.arms[self.selected]

    @property
    def t(self) -> float:
        return self.arms[0].runner.t

    def post(self, cmd: Command) -> None:
        if not isinstance(cmd, Command):
            raise TypeError(f"{cmd!r} is not a lab command (opspace_lab.live.commands)")
        self.intake.post(cmd)

    def notify(self, text: str) -> None:
        self.messages.append(text)
        self._notice_at = self.clock()

    def notice(self) -> str | None:
        """The latest notice while it is fresh (NOTICE_LIFETIME), else None: the page shows one at a time."""
        return self.messages[-1] if self.messages and self.clock() - self._notice_at < NOTICE_LIFETIME else None

    def dispatch(self, cmd: Command) -> None:
        """The one dispatcher: a command acts on what it names (the lab, every arm, or the arm of its index)."""
        try:
            cmd.act(self)
        except ValueError as err:  # a command the gate let through but the lab cannot apply
            self.notify(f"refused: {err}")
        if cmd.rebuilds:
            self.drags.end_mirrors("drag end (the arms started over)")
            self._reanchor()

    def set_speed(self, speed: float) -> None:
        self.pacing.ask(speed)
        self._reanchor()

    def set_paused(self, paused: bool) -> None:
        self.paused = paused
        self._reanchor()
        for a in self.arms:
            a.event("paused" if paused else "resumed")

    def set_recording(self, on: bool) -> None:
        for a in self.arms:
            was = a.recording.on
            a.recording.switch(on, "recording on")
            if a.recording.on and not was:
                a.event("recording on")

    def select(self, arm: int) -> None:
        self.selected = arm_index(arm, len(self.arms))

    # -- the loop ---------------------------------------------------------------------------------------------
    def tick(self, steps: int | None = None) -> int:
        """Drain the mailbox, then advance every arm by the same `steps` (or as many as real time asks for)."""
        self.stepping.check(self.notify)
        while self.schedule and self.schedule[0][0] <= self.t + 1e-9:  # a lesson's actions due by now
            self.schedule.pop(0)[1](self)
        for cmd in self.intake.due(self.clock()):
            if self._stop.is_set():  # stopping: what is left of a burst is not applied
                break
            self.dispatch(cmd)
        manual = steps is not None
        self._realtime = not manual  # the lab's own thread: a law too slow for real time is replaced (Arm.run)
        if steps is None:
            if self.pacing.adapt(self.clock(), self.paused):
                self._reanchor()
            steps = self.steps_due()
        self._step_all(steps)
        send = any(a.recording.due() for a in self.arms)
        for a in self.arms:
            a.finish_tick(send)
        now = self.clock()
        self.pacing.measure(now, self.t, self.paused)
        if self.published.due(now) or manual:
            self._publish()
        return steps

    def steps_due(self) -> int:
        """The physics steps real time asks for now (at the clock's speed); at most MAX_CATCH_UP of sim time,
        beyond which the lab lets the rest go (and the real-time factor says so)."""
        if self.paused:
            return 0
        dt = self.arms[0].runner.sim.dt
        wall, sim = self._anchor
        steps = int((sim + (self.clock() - wall) * self.pacing.speed - self.t) / dt)
        if steps * dt > MAX_CATCH_UP:
            steps = int(MAX_CATCH_UP / dt)
            self._reanchor()
        return steps

    def _step_all(self, steps: int) -> bool:
        """`steps` physics steps of every arm, each in one go but for a mirrored drag (Drags.step_mirrored); False
        where the lab started over (its clock with it)."""
        if self.drags.dragged is not None:
            return self.drags.step_mirrored(steps, self._advance)
        return all(self._advance(a, steps) for a in self.arms)

    def _advance(self, arm: Arm, steps: int) -> bool:
        """`steps` physics steps of one arm (Arm.run), restarted where its law diverged
        (Arm.restart_after_divergence); False where it diverged again and the lab started over at its defaults."""
        while steps > 0:
            taken, message = arm.run(steps, self._realtime)
            steps -= taken
            if message is not None and not arm.restart_after_divergence(message):
                self.restore_defaults(f"Arm {arm.index + 1} diverged again right after a reset ({message}); the "
                                      "lab's defaults were restored (preset, model, knobs, controllers and task).")
                return False
        return True

    def restore_defaults(self, text: str, reason: str = "reset after divergence") -> None:
        """Every arm at its first controller, the lab's default task and ideal plant, from t = 0."""
        self.notify(text)
        self.drags.end_mirrors("drag end (the arms started over)")
        for a in self.arms:
            keep = a.settings
            a.settings = ArmSettings(controller=a.initial_controller, drag_stiffness=keep.drag_stiffness,
                                     drag_max_force=keep.drag_max_force)
            a.new_run(reason)
        self._reanchor()

    def _reanchor(self) -> None:
        self._anchor = (self.clock(), self.t)
        self.pacing.restart(self._anchor[0], self._anchor[1])

    def _publish(self) -> None:
        self.published.put(lab_snapshot(self), self.clock())

    def snapshot(self) -> LabSnapshot:  # the latest published state
        return self.published.latest()

    def fresh_snapshot(self, timeout: float = 0.05) -> LabSnapshot:
        """A snapshot made after this call (at the next tick) or, after `timeout` [s], the latest: what the page
        draws, so that snapshots are made at the 3D view's rate (published.Published)."""
        return self.published.fresh(timeout)

    # -- the thread -------------------------------------------------------------------------------------------
    def start(self) -> None:
        """Run in real time in a thread of its own."""
        self._reanchor()
        self._thread = threading.Thread(target=self._run, name="opspace-lab-sim", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            t0 = self.clock()
            try:
                self.tick()
            except Exception as err:  # never let the simulation thread die: report, start over
                self.recover(err)
            time.sleep(max(0.0, TICK_PERIOD - (self.clock() - t0)))

    def recover(self, err: Exception) -> None:
        """After an exception in a tick: log it, say so on the page, start over at the defaults (if that fails
        too, without recording)."""
        log.error("simulation error, the lab resets to its defaults: %s\n%s", err, traceback.format_exc())
        self.paused, self.intake.pending = False, {}
        text = f"Simulation error ({type(err).__name__}: {err}); the lab was reset to its defaults."
        try:
            self.restore_defaults(text, "reset after an error")
        except Exception as err2:
            log.error("reset after an error failed (%s); starting over without recording", err2)
            for a in self.arms:
                a.recording.recorder, a.recording.on, a.recording.path = None, False, None
            self.restore_defaults(text, "reset after an error")

    def stop(self) -> None:
        """Stop the thread and finalise every arm's recording."""
        self._stop.set()
        self.stepping.stop()
        if self._thread is not None:  # its tick ends first (never closed under it: index.json stays whole)
            self._thread.join(timeout=60)
            if self._thread.is_alive():
                log.error("the simulation thread did not stop within 60 s; its open segments are left as they are")
                return
        for a in self.arms:
            a.recording.close("end: server stopped")
            a.close()


__all__ = ["REBUILD_INTERVAL", "Lab", "LabSnapshot", "MAX_ARMS", "TAU_JUMP_LIMIT", "parse_controllers"]
