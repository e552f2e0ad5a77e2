"""The only channel from the simulation thread to its readers (the scene thread, the CLI, tests): the latest
LabSnapshot, made when one is wanted (mailbox.py is the channel the other way)."""

from __future__ import annotations

import threading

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
