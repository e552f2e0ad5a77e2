"""Pacing: how the lab keeps its physics in real time, decided in one place, in the simulation thread.

One object measures the real-time factor (sim seconds per wall second, over the speed asked for), and from it
decides the two things that can give: first the 3D view's rate (fewer scene messages for every browser, whose
serialisation shares the physics' core), then the clock's speed (slowed to what the machine keeps, and said so).
What it decided, and the status line that says it, are published in the lab's snapshot; the scene thread only
reads them. `now` is the lab's clock (time.monotonic, or a test's).
"""

from __future__ import annotations

import logging

SCENE_RATE = 30.0  # [Hz] the 3D view of one arm
SIDE_SCENE_RATE = 15.0  # [Hz] with several arms, at most: the scene's messages grow with arms x browsers
MIN_SCENE_RATE = 8.0  # [Hz] the view is never sent less often than this
RATE_CHECK = 2.0  # [s] of wall time between two adaptations of the scene rate
SLOW_CHECK = 3.0  # [s] of wall time between two checks of the clock
CONNECT_GRACE = 10.0  # [s] after a browser connects, no slow-down: its first scene (every mesh) is a burst
SPEED_UP_ABOVE = 0.98  # a slowed clock kept this well goes back up by half (at least 0.05), to the speed asked
SLOW_BELOW = 0.9  # below this at two checks running, the clock is slowed to what the machine keeps (below 0.98 the
#                  page warns, and the 3D view is sent less often first; the margin keeps jitter from ratcheting it)
VIEW_DOWN_BELOW, VIEW_UP_ABOVE = 0.97, 0.99  # real-time factors at which the view's rate goes down, and up
SPEED_HINT = "fewer arms or tabs help."  # what helps: each page renders on some machine's cores
STATUS_LINE_CHARS = 56  # [characters] of one line of the panel at 1366x768 (342 px of about 5.9 px each, less a margin)

log = logging.getLogger("opspace_lab.live")


def max_scene_rate(arms: int) -> float:
    return SCENE_RATE if arms == 1 else SIDE_SCENE_RATE


class Pacing:
    def __init__(self, arms: int, now: float):
        self.arms = arms
        self.max_rate = max_scene_rate(arms)
        self.scene_rate = self.max_rate  # [Hz]
        self.asked = 1.0  # the speed the GUI asked for
        self.speed = 1.0  # the clock's speed now (below `asked` where slowed)
        self.slowed = False
        self.rtf = 1.0  # what the last second kept, of `speed`
        self._mark = (now, 0.0)  # (clock, sim time) of the last measurement
        self._rate_mark = self._slow_mark = now
        self._behind = 0  # checks running that found the real-time factor below SLOW_BELOW
        self._grace_until = 0.0

    def ask(self, speed: float) -> None:
        """The GUI's speed: that is the clock's, and nothing is slowed."""
        self.asked = self.speed = float(speed)
        self.slowed = False

    def client_joined(self, now: float) -> None:
        self._grace_until = now + CONNECT_GRACE

    def restart(self, now: float, t: float) -> None:
        """The clock was set anew (a reset, a pause ended): measure from here."""
        self._mark = (now, t)

    def measure(self, now: float, t: float, paused: bool) -> None:
        """The real-time factor over the last second or more."""
        t0, sim0 = self._mark
        if now - t0 > 1.0:
            self.rtf = 1.0 if paused else max(0.0, (t - sim0) / (now - t0) / max(self.speed, 1e-9))
            self._mark = (now, t)

    def adapt(self, now: float, paused: bool) -> bool:
        """The view's rate, then the clock's speed; True when the speed changed (the lab re-anchors its clock)."""
        self.adapt_view(now, paused)
        return self.adapt_clock(now, paused)

    def adapt_view(self, now: float, paused: bool) -> None:
        """Below VIEW_DOWN_BELOW the view is sent less often (x 0.7, to MIN_SCENE_RATE); above VIEW_UP_ABOVE a step
        back up (2 Hz, to the arms' maximum)."""
        if paused or now - self._rate_mark < RATE_CHECK:
            return
        self._rate_mark = now
        if self.rtf < VIEW_DOWN_BELOW:
            self.scene_rate = max(MIN_SCENE_RATE, 0.7 * self.scene_rate)
        elif self.rtf >= VIEW_UP_ABOVE:
            self.scene_rate = min(self.max_rate, self.scene_rate + 2.0)

    def adapt_clock(self, now: float, paused: bool) -> bool:
        """Where the machine cannot keep the arms in real time (below SLOW_BELOW at two checks running, never in
        the grace after a browser connects), the clock runs slower, at what it keeps; kept up, back by half."""
        if now - self._slow_mark < SLOW_CHECK:
            return False
        self._slow_mark = now
        if paused or now < self._grace_until:
            self._behind = 0
            return False
        self._behind = self._behind + 1 if self.rtf < SLOW_BELOW else 0
        if self._behind >= 2 and self.speed > 0.1:  # behind, twice running: down to what was kept
            new = max(0.1, round(0.05 * int(self.speed * self.rtf / 0.05 + 1e-9), 2))
            self._behind = 0
        elif self.slowed and self.rtf >= SPEED_UP_ABOVE and self.speed < self.asked:
            new = min(self.asked, round(max(self.speed + 0.05, 1.5 * self.speed), 2))
        else:
            return False
        self.speed, self.slowed, self.rtf = new, new < self.asked, 1.0
        log.warning(f"the clock {'is slowed to' if self.slowed else 'is back at'} {new:g}x real time with "
                    f"{self.arms} arm{'s' if self.arms > 1 else ''}" + (f": {SPEED_HINT}" if self.slowed else ""))
        return True

    def speed_text(self) -> str:
        """The status's second line: the clock's speed, kept or not, and the 3D view's rate; bold, with what helps,
        where the machine cannot keep up. At most STATUS_LINE_CHARS: one line of the panel, so that the demo's
        controls under it stay where they are at 1366x768 whatever it says."""
        if self.slowed:
            return f"**Clock slowed to {self.speed:.2f}x: {SPEED_HINT}**"
        if self.rtf < 0.98:
            return f"**Behind ({self.rtf:.2f} of {self.speed:g}x): {SPEED_HINT}**"
        if self.scene_rate < self.max_rate:
            return f"3D view at {self.scene_rate:.0f} Hz to keep the physics in real time."
        return f"Clock at {self.speed:g}x real time, kept {self.rtf:.2f}; 3D view {self.scene_rate:.0f} Hz."

    def status(self, t: float, paused: bool, dragging: bool, saturated: int, step: str = "") -> str:
        """The status of the page, two lines of the panel: the clock and the arms, then the speed (speed_text;
        paused, what the clock will do when it goes on); a third, `step`, while the arms run the reference step."""
        clock = (f"t = {t:.1f} s, {self.arms} arm{'s' if self.arms > 1 else ''}, saturated steps {saturated}"
                 f"{', dragging' if dragging else ''}.")
        slowed = " (slowed)" if self.slowed else " real time"
        speed = f"Paused; the clock goes on at {self.speed:g}x{slowed}." if paused else self.speed_text()
        return f"{clock}  \n{speed}" + (f"  \n{step}" if step else "")
