"""The live numbers of one arm: the leaderboard's score (Table 1, live) and the plots' history.

    CycleScore   the RMS of |p_d - p| over each whole task cycle (task_cycle), from the arm's ring log
    PlotHistory  samples at PLOT_RATE of the hand's position error, orientation error and how far a push moved
                 the elbow (PushDisplacement), as named fields, and the hand's trace; the latest push's peaks
                 (PushPeaks), which the page's readout shows until the next push
Pure bookkeeping over arrays: no threads, no clock.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, replace

import numpy as np

from ..control.tasks import FIGURE8, STAR
from ..model.spatial import orientation_error
from ..record.metrics import RunningRms

HISTORY = 10.0  # [s] of the live plots
PLOT_RATE = 30.0  # [Hz] samples of the live plots
TRACE = 4 * 60  # hand positions in the trace (8 s at PLOT_RATE)
SETTLE = 2.0  # [s] after a push or drag ends, its peaks still count: the arm's answer to it (PushPeaks)


def task_cycle(task) -> tuple[float, float] | None:
    """(start, length) [s] of task time of a task's cycles, over which the live leaderboard takes its RMS: from the
    start of the task's window, a figure 8's period (after its ramp), a star's sixteen movements, the step's
    window (one cycle); None for holding the pose."""
    if task.name == "hold":
        return None
    lo, hi = task.window
    return lo, task.param if task.pattern == FIGURE8 else hi - lo


class CycleScore:
    """`last` [m]: the RMS position error over the last whole task cycle completed (None until one is)."""

    def __init__(self, k: int = 0):
        self.restart(k)

    def restart(self, k: int) -> None:
        """Start over (a new task, controller or gain setting): the next whole cycle counts."""
        self.last: float | None = None
        self._task, self._index, self._cycle, self.k = None, -1, RunningRms(), k

    def update(self, log, k1: int, ring: int, task, task_start: float, dt: float) -> None:
        """Take in the log rows since the last call, up to step k1 (rows at k % ring)."""
        cycle = task_cycle(task)
        if self._task is not task or cycle is None or k1 <= self.k:
            self._task, self._index, self._cycle, self.k = task, -1, RunningRms(), k1
            return
        start, length = cycle
        ks = np.arange(max(self.k, k1 - ring), k1)
        rows = ks % ring
        e = log["p_target"][rows] - log["p"][rows]
        c = np.floor((ks * dt - task_start - start) / length + 1e-9).astype(int)
        whole = int(round(length / dt))
        for i in np.unique(c):
            if i != self._index:
                if self._index >= 0 and self._cycle.count >= whole - 1:  # the cycle just ended, seen from its start
                    self.last = self._cycle.value
                self._index, self._cycle = i, RunningRms()
            if i >= 0:
                self._cycle.add(e[c == i])
        self.k = k1


@dataclass(frozen=True)
class History:
    """The plots' samples, oldest first."""

    t: np.ndarray  # (H,) [s]
    position_error: np.ndarray  # (H,) [m] |p_d - p|
    orientation_error: np.ndarray  # (H,) |e_o| of eq. (72) (0 for position-only tasks)
    elbow_displacement: np.ndarray  # (H,) [m] how far the latest push or drag moved the elbow (PushDisplacement;
    #                                 0 before any)
    push: PushPeaks | None = None  # the latest push's peaks (None: no push since the last change)

    def __len__(self) -> int:
        return len(self.t)


@dataclass(frozen=True)
class PushPeaks:
    """What the latest push or drag did: the largest hand error |p_d - p| and elbow displacement (PushDisplacement)
    sampled from its first sample under a force to SETTLE after its last (a longer drag: all of it)."""

    t: float  # [s] the push's first sample under a force
    hand: float  # [m] the peak hand position error
    elbow: float  # [m] the peak elbow displacement the push caused
    done: bool = False  # SETTLE has passed since the push ended: the figures are final


class PushDisplacement:
    """How far a push (or drag) moved the elbow, and nothing else: |e(t) - e(t0) - (r(t) - r(t0))|, e the elbow's
    position, t0 the last sample before the push began, r the elbow's own unpushed motion. On a periodic task (a
    figure 8 after its ramp, a star) r is the elbow's path over the last whole task cycle before the push, in which
    nothing pushed and nothing changed (the motion repeats: its unpushed residual is below 0.1 mm for every
    controller, under ideal and sarcos); on hold and step, or where no such cycle was seen yet, r is constant
    (from where the elbow was when the push began). 0 before the first push; a change (controller, gains, task)
    ends the measurement, since the unpushed motion changes with it."""

    def __init__(self):
        self._seen: deque = deque(maxlen=int(17 * PLOT_RATE))  # (t, elbow): the longest cycle (16 s) and more
        self._quiet_from = None  # sim time [s] since which nothing pushed and nothing changed
        self._ref = None  # (cycle start [s], length [s], sample times (K,), elbows (K, 3)) or None: constant
        self._t0 = None  # (elbow at t0, r(t0)) of the present push; None: no push measured
        self._pushing = False
        self.peaks: PushPeaks | None = None  # the latest push's (None: none since the last change)
        self._ended = None  # sim time [s] the latest push ended (None: it goes on, or none)

    def changed(self, t: float | None = None) -> None:
        """A change of the unpushed motion (controller, gains, task): the measurement ends, a new cycle is needed;
        t: when (None: from the next sample without a force). The readout's peaks go too: they were another
        law's (or task's) answer."""
        self._quiet_from, self._ref, self._t0, self.peaks = t, None, None, None

    def _r(self, t: float) -> np.ndarray:
        if self._ref is None:
            return np.zeros(3)
        c0, T, ts, es = self._ref
        x = (t - c0) % T
        return np.array([np.interp(x, ts - c0, es[:, i], period=T) for i in range(3)])

    def _cycle(self, t: float, task, task_start: float):
        """The last whole quiet cycle before t on a periodic task, or None."""
        cycle = task_cycle(task)
        if cycle is None or task.pattern not in (FIGURE8, STAR) or self._quiet_from is None:
            return None  # hold, step: the elbow's unpushed motion is rest
        T = cycle[1]
        c0 = t - T
        if c0 < max(self._quiet_from, task_start + cycle[0]) or len(self._seen) < 2:
            return None
        a = np.array([(s, *e) for s, e in self._seen if s >= c0 - 1e-9])
        return (c0, T, a[:, 0], a[:, 1:]) if len(a) >= 0.9 * T * PLOT_RATE else None

    def sample(self, t: float, elbow: np.ndarray, pushed: bool, task, task_start: float, hand: float = 0.0) -> float:
        """The plotted value [m] at this sample; pushed: a force acts on the arm now; hand: the hand's position
        error now [m] (for the push's peaks)."""
        begins = pushed and not self._pushing
        if begins:  # a push begins: measured from the last sample before it
            if self._ref is None:
                self._ref = self._cycle(t, task, task_start)
            t_prev, e_prev = self._seen[-1] if self._seen else (t, elbow)
            self._t0 = (e_prev, self._r(t_prev))
        elif self._pushing and not pushed:
            self._ended = t
        self._pushing = pushed
        if pushed:
            self._quiet_from = None
        elif self._quiet_from is None:
            self._quiet_from = t
        self._seen.append((t, elbow.copy()))
        if self._t0 is None:
            return 0.0
        e0, r0 = self._t0
        d = float(np.linalg.norm(elbow - e0 - (self._r(t) - r0)))
        self._peak(t, d, float(hand), begins, pushed)
        return d

    def _peak(self, t: float, elbow: float, hand: float, begins: bool, pushed: bool) -> None:
        """The latest push's peaks, from its first sample under a force to SETTLE after its last."""
        if begins:
            self.peaks, self._ended = PushPeaks(t, hand, elbow), None
        p = self.peaks
        if p is None or p.done:
            return
        if not pushed and self._ended is not None and t > self._ended + SETTLE:
            self.peaks = replace(p, done=True)
        elif hand > p.hand or elbow > p.elbow:
            self.peaks = replace(p, hand=max(p.hand, hand), elbow=max(p.elbow, elbow))


class Ring:
    """The last `size` rows of width `width` appended, in a preallocated array; `array()` copies them out, oldest
    first (two slices: a snapshot of the plots costs the same whatever their length)."""

    def __init__(self, size: int, width: int):
        self._a, self._n = np.zeros((size, width)), 0

    def append(self, row) -> None:
        self._a[self._n % len(self._a)] = row
        self._n += 1

    def clear(self) -> None:
        self._n = 0

    def __len__(self) -> int:
        return min(self._n, len(self._a))

    def array(self) -> np.ndarray:
        size, i = len(self._a), self._n % len(self._a)
        return self._a[:self._n].copy() if self._n <= size else np.concatenate((self._a[i:], self._a[:i]))


class PlotHistory:
    """Samples for the plots and the trace, taken from the arm's log rows at PLOT_RATE of sim time."""

    def __init__(self):
        self._rows = Ring(int(HISTORY * PLOT_RATE), 4)  # t, |p_d - p|, |e_o|, the elbow's displacement
        self.trace = Ring(TRACE, 3)
        self.next_t = 0.0
        self.elbow = PushDisplacement()

    def clear_trace(self, t: float | None = None) -> None:
        """A new task: its predecessor's trace goes, and the elbow's measurement ends."""
        self.trace.clear()
        self.elbow.changed(t)

    def due(self, t: float) -> bool:
        return t >= self.next_t

    def sample(self, log, row: int, t: float, task, task_start: float) -> None:
        self.next_t = t + 1.0 / PLOT_RATE
        p = log["p"][row]
        e_o = orientation_error(log["quat_target"][row], log["quat"][row]) if task.orientation else np.zeros(3)
        err = float(np.linalg.norm(log["p_target"][row] - p))
        elbow = self.elbow.sample(t, log["elbow"][row], log["link"][row, 0] >= 0, task, task_start, err)
        self._rows.append((t, err, np.linalg.norm(e_o), elbow))
        self.trace.append(p)

    def history(self) -> History:
        a = self._rows.array()
        return History(a[:, 0], a[:, 1], a[:, 2], a[:, 3], self.elbow.peaks)

    def trace_points(self) -> np.ndarray:
        return self.trace.array()


def leaderboard(arms) -> tuple[tuple[int, int | str, float | None], ...]:
    """(arm, controller, RMS position error [m] over the last whole task cycle) of live Arms, best first, unscored
    last (the page's leaderboard)."""
    rows = [(a.index, a.settings.controller, a.score.last) for a in arms]
    return tuple(sorted(rows, key=lambda r: (r[2] is None, r[2] or 0.0)))
