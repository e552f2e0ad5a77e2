"""Side by side: up to eight arms live, one controller each, on one sim clock, the same task, plant and pushes.

Each arm is a LiveLab (its own plant, controller, log, plots and recording segments) recording into one shared
Session (one folder, one index.json, one budget); SideBySide owns the thread and the mailbox and steps the arms in
lockstep, one physics step of every arm at a time. Commands for the plant and the task (task, preset, model,
knobs, speed, pause, reset, recording, the scripted push) reach every arm in the same tick, so they act at the
same sim instant; controller, gain setting and gains go to the selected arm. A drag on one arm is mirrored (by
default) to every other: at every step, the dragged arm's spring force, the same force in world coordinates, at the
same point of the same link in that link's coordinates. An arm that diverges starts over at the default posture on
the shared clock; the others go on.
"""

from __future__ import annotations

import logging
import threading
import time
import traceback
from pathlib import Path

from ..control.catalog import controller_info
from ..model.robot import Robot
from ..record.writer import MAX_RECORDING_GB
from .lab import CommandIntake, LabSettings, LiveLab, Session
from .mailbox import Mailbox

MAX_ARMS = 8
PER_ARM = ("controller", "setting", "gain")  # act on the selected arm
PUBLISH_PERIOD = 1 / 15  # [s] between two snapshots of an arm (the scene thread draws at 15 Hz at most)
SLOW_CHECK = 3.0  # [s] of wall time between two checks of the real-time factor
CONNECT_GRACE = 10.0  # [s] after a browser connects, no slow-down: its first scene (every mesh) is a burst
SPEED_UP_ABOVE = 0.98  # a slowed clock kept this well goes back up by half (at least 0.05), to the speed asked
SLOW_BELOW = 0.9  # below this at two checks running, the clock is slowed to what the machine keeps (below 0.98 the
#                  page warns, and the 3D view is sent less often first; the margin keeps jitter from ratcheting it)

log = logging.getLogger("opspace_lab.server")


def parse_controllers(values) -> tuple[int, ...]:
    """`serve --controllers`: numbers 1-8 (or names), each once, or "all"."""
    values = list(values)
    if values == ["all"]:
        return tuple(range(1, MAX_ARMS + 1))
    numbers = tuple(controller_info(v if not str(v).isdigit() else int(v)).number for v in values)
    if not numbers or len(set(numbers)) != len(numbers):
        raise ValueError(f"--controllers takes each of 1-8 at most once (or all), got {' '.join(map(str, values))}")
    return numbers


class SideBySide(CommandIntake):
    """The arms and their one clock. Thread-safe entry points: `mailbox.post(...)`, `start()`, `stop()`, as for a
    LiveLab, and each arm's `snapshot()`; commands are a LiveLab's, plus ("select", arm index), ("mirror", on) and
    drag_start's fifth argument, the index of the dragged arm."""

    def __init__(self, robot: Robot, controllers, recordings: str | Path | None = "recordings",
                 clock=time.monotonic, max_recording_gb: float = MAX_RECORDING_GB):
        self.controllers = parse_controllers(controllers)
        self.robot, self.clock = robot, clock
        self.mailbox = Mailbox()
        self._pending: dict = {}
        self._last_rebuild = -1e9
        self.session = Session(Path(recordings) if recordings else None, max_recording_gb)
        self.arms = [LiveLab(robot, recordings, clock, LabSettings(controller=c), session=self.session, arm=i)
                     for i, c in enumerate(self.controllers)]
        for a in self.arms:
            a.publish_period = PUBLISH_PERIOD
        self.selected = 0
        self.mirror = True
        self._dragged: int | None = None  # the arm whose spring the others follow
        self.slowed = ""  # what the page says when the clock was slowed down to what this machine keeps
        self.asked = 1.0  # the speed the GUI asked for
        self._slow_mark = clock()
        self._behind = 0  # checks running that found the real-time factor below SLOW_BELOW
        self._grace_until = 0.0  # no slow-down before this (clock): a browser connected (CONNECT_GRACE)
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()

    @property
    def lab(self) -> LiveLab:
        """The selected arm."""
        return self.arms[self.selected]

    # -- commands ---------------------------------------------------------------------------------------------
    def _route(self, cmd: tuple) -> None:
        kind, *args = cmd
        if kind == "select":
            i = args[0]
            if isinstance(i, bool) or not isinstance(i, int) or not 0 <= i < len(self.arms):
                raise ValueError(f"arm {i!r}: allowed 0 to {len(self.arms) - 1}")
            self.selected = i
        elif kind == "mirror":
            self.mirror = bool(args[0])
        elif kind == "client_joined":
            self._grace_until = self.clock() + CONNECT_GRACE
        elif kind == "speed":
            self.asked, self.slowed = float(args[0]), ""
            for a in self.arms:
                a._apply(cmd)
        elif kind in PER_ARM:
            self.lab._apply(cmd)
        elif kind == "drag_start":
            client, body, grab, pointer, arm = args
            if isinstance(arm, bool) or not isinstance(arm, int) or not 0 <= arm < len(self.arms):
                raise ValueError(f"drag on arm {arm!r}: allowed 0 to {len(self.arms) - 1}")
            self._end_mirrors("drag end (another drag began)")
            self.arms[arm]._apply(("drag_start", client, body, grab, pointer))
            if self.mirror:
                self._start_mirrors(arm, body)
        elif kind == "drag_update":
            if self._dragged is not None:
                self.arms[self._dragged]._apply(cmd)
            else:
                for a in self.arms:
                    a._apply(cmd)
        elif kind in ("drag_end", "client_gone"):
            for a in self.arms:
                a._apply(cmd)
            self._end_mirrors("drag end (mirrored)")
        else:  # the task, the plant, the clock, recording, the scripted push: every arm, this same tick
            for a in self.arms:
                a._apply(cmd)

    def _start_mirrors(self, arm: int, body: str) -> None:
        row = self.arms[arm].runner.sim.perturbation()  # force, point, link, local point
        local = row[7:10].copy()
        self._dragged, self._mirror_link = arm, (body, local)
        for i, a in enumerate(self.arms):
            if i != arm:
                a.runner.sim.set_push(body, local, row[0:3])
                a._event(f"drag start (mirrored from arm {arm + 1}): {body} at ({local[0]:.3f}, {local[1]:.3f}, "
                         f"{local[2]:.3f}) m in its frame")

    def _end_mirrors(self, text: str) -> None:
        if self._dragged is None:
            return
        for i, a in enumerate(self.arms):
            if i != self._dragged:
                a.runner.sim.clear_push()
                a._event(text)
        self._dragged = None

    # -- the loop ---------------------------------------------------------------------------------------------
    def tick(self, steps: int | None = None) -> int:
        """Drain the mailbox, then advance every arm by the same `steps` (or as many as real time asks for)."""
        for cmd in self._due_commands():
            try:
                self._route(cmd)
            except ValueError as err:
                self.lab._notify(f"refused: {err}")
        if steps is None:
            self._keep_up()
            steps = self.arms[0].steps_due()
        for _ in range(steps):
            self._step_all()
        for a in self.arms:
            a.finish_tick()
        return steps

    def _keep_up(self) -> None:
        """Where the machine cannot keep the arms in real time, run the clock slower (speed below 1), at what
        it keeps, and say so: the lab never falls behind silently."""
        now = self.clock()
        if now - self._slow_mark < SLOW_CHECK:
            return
        self._slow_mark = now
        first = self.arms[0]
        rtf, speed = first._rtf, first.settings.speed
        if first.paused or now < self._grace_until:
            self._behind = 0
            return
        self._behind = self._behind + 1 if rtf < SLOW_BELOW else 0
        if self._behind >= 2 and speed > 0.1:  # behind, twice running: down to what was kept
            new = max(0.1, round(0.05 * int(speed * rtf / 0.05 + 1e-9), 2))
            self._behind = 0
        elif self.slowed and rtf >= SPEED_UP_ABOVE and speed < self.asked:  # kept up: back toward the speed asked
            new = min(self.asked, round(max(speed + 0.05, 1.5 * speed), 2))
        else:
            return
        self.slowed = "" if new >= self.asked else (
            f"This machine cannot keep {len(self.arms)} arms at {self.asked:g}x real time: the lab runs its clock "
            f"at {new:.2f}x.")
        log.warning(self.slowed or f"the clock is back at {new:g}x")
        for a in self.arms:
            a._apply(("speed", new))
            a._rtf = 1.0

    def _step_all(self) -> None:
        d = self._dragged
        if d is None:
            for a in self.arms:
                a.step_once()
            return
        source = self.arms[d]
        diverged = source.step_once()  # its spring's force for this step, from its own state
        if diverged or source.drag_owner is None:
            self._end_mirrors("drag end (the dragged arm started over)")
            for i, a in enumerate(self.arms):
                if i != d:
                    a.step_once()
            return
        force = source.runner.sim.push_state()[0]
        for i, a in enumerate(self.arms):
            if i != d:
                if a.runner.sim.push_active:
                    a.runner.sim.set_push_force(force)
                a.step_once()

    def leaderboard(self) -> list[tuple[int, int, float | None]]:
        """(arm, controller, RMS position error [m] over the last whole task cycle), best first, unscored last."""
        rows = [(i, a.settings.controller, a.last_cycle_rms) for i, a in enumerate(self.arms)]
        return sorted(rows, key=lambda r: (r[2] is None, r[2] or 0.0))

    def _reanchor(self) -> None:
        for a in self.arms:
            a._reanchor()

    def recover(self, err: Exception) -> None:
        """After an exception in a tick: log it, say so, and start every arm over at t = 0 with its controller
        and the paper's gains (the task and plant settings are kept)."""
        log.error("simulation error, the arms start over: %s\n%s", err, traceback.format_exc())
        self._pending, self._dragged = {}, None
        for a in self.arms:
            a._notify(f"Simulation error ({type(err).__name__}: {err}); every arm started over.")
            a.settings.gain_overrides, a.paused = {}, False
            a._new_run("reset after an error")

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        for a in self.arms:
            a._close_recorder("end: server stopped")

    @property
    def session_dir(self) -> Path | None:
        return self.session.dir

    @property
    def segments(self) -> list[dict]:
        return self.session.segments
