"""The only channel from the simulation thread to its readers (the scene thread, the CLI, tests): the latest
LabSnapshot, made when one is wanted (lab_snapshot: what it holds; mailbox.py is the channel the other way)."""

from __future__ import annotations

import threading

from ..model import compiled
from .scoring import leaderboard
from .status import LabSnapshot, LabStatus

PUBLISH_PERIOD = 0.25  # [s] of wall time: a snapshot at least this often when nobody asks for one (fresh)


class Published:
    """The latest snapshot behind a lock. A reader that draws (the page's scene thread) asks for a fresh one; the
    simulation thread makes one at its next tick after such a request, or every PUBLISH_PERIOD: a snapshot of
    eight arms costs about a millisecond, so it is made at the 3D view's rate, not at the tick's."""

    def __init__(self):
        self._lock = threading.Lock()
        self._latest = None
        self._wanted, self._made = threading.Event(), threading.Event()
        self._at = float("-inf")

    def due(self, now: float) -> bool:
        """(the simulation thread) Whether to make a snapshot now; a request is taken by saying so."""
        if self._wanted.is_set() or now - self._at >= PUBLISH_PERIOD:
            self._wanted.clear()
            return True
        return False

    def put(self, snapshot, now: float) -> None:
        """(the simulation thread) The new latest snapshot, made at wall time `now`."""
        with self._lock:
            self._latest, self._at = snapshot, now
        self._made.set()

    def latest(self):
        with self._lock:
            return self._latest

    def fresh(self, timeout: float):
        """A snapshot made after this call (within `timeout` [s] of wall time), or else the latest."""
        self._made.clear()
        self._wanted.set()
        self._made.wait(timeout)
        return self.latest()


def lab_snapshot(lab) -> LabSnapshot:
    """What the lab publishes (live.lab.Lab, in its own thread): its status line and every arm's snapshot."""
    p, arm = lab.pacing, lab.arm
    dragging = any(a.drag_owner is not None for a in lab.arms)
    status = LabStatus(
        t=lab.t, rtf=p.rtf, speed=p.speed, slowed=p.slowed, scene_rate=p.scene_rate,
        text=p.status(lab.t, lab.paused, dragging, sum(a.saturated for a in lab.arms), lab.stepping.text()),
        paused=lab.paused, step=compiled.running(),
        selected=lab.selected, mirror=lab.drags.mirror, controller=arm.settings.controller,
        setting=arm.settings.setting, recording=any(a.recording.on for a in lab.arms),
        session_dir=str(lab.session.dir) if lab.session.dir else None, messages=tuple(lab.messages),
        notice=lab.notice(), leaderboard=leaderboard(lab.arms),
        course=lab.course.status() if lab.course is not None else None, generation=lab.generation)
    return LabSnapshot(lab.t, tuple(a.snapshot() for a in lab.arms), status)
