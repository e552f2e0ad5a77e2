"""The live numbers of one arm: the leaderboard's score (Table 1, live) and the plots' history.

    CycleScore   the RMS of |p_d - p| over each whole task cycle (task_cycle), from the arm's ring log
    PlotHistory  samples at PLOT_RATE of the hand's position error, orientation error and the elbow's displacement
                 from the start of the task cycle, as named fields, and the hand's trace
Pure bookkeeping over arrays: no threads, no clock.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from ..control.tasks import FIGURE8
from ..model.spatial import orientation_error
from ..record.metrics import RunningRms

HISTORY = 10.0  # [s] of the live plots
PLOT_RATE = 30.0  # [Hz] samples of the live plots
TRACE = 4 * 60  # hand positions in the trace (8 s at PLOT_RATE)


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
    elbow_displacement: np.ndarray  # (H,) [m] from the elbow's position at the start of the task cycle

    def __len__(self) -> int:
        return len(self.t)


class PlotHistory:
    """Samples for the plots and the trace, taken from the arm's log rows at PLOT_RATE of sim time."""

    def __init__(self):
        self._rows: deque = deque(maxlen=int(HISTORY * PLOT_RATE))
        self.trace: deque = deque(maxlen=TRACE)
        self.next_t = 0.0
        self._cycle = None
        self._elbow0 = None

    def clear_trace(self) -> None:
        """A new task: its predecessor's trace and elbow reference go."""
        self.trace.clear()
        self._cycle = None

    def due(self, t: float) -> bool:
        return t >= self.next_t

    def sample(self, log, row: int, t: float, task, task_start: float) -> None:
        self.next_t = t + 1.0 / PLOT_RATE
        cycle = task_cycle(task)
        index = -1 if cycle is None else int((t - task_start - cycle[0]) // cycle[1])
        if index != self._cycle or self._elbow0 is None:  # a new task cycle: the elbow is measured from here
            self._cycle, self._elbow0 = index, log["elbow"][row].copy()
        p = log["p"][row]
        e_o = orientation_error(log["quat_target"][row], log["quat"][row]) if task.orientation else np.zeros(3)
        self._rows.append((t, np.linalg.norm(log["p_target"][row] - p), np.linalg.norm(e_o),
                           np.linalg.norm(log["elbow"][row] - self._elbow0)))
        self.trace.append(p.copy())

    def history(self) -> History:
        a = np.array(self._rows) if self._rows else np.zeros((0, 4))
        return History(a[:, 0], a[:, 1], a[:, 2], a[:, 3])

    def trace_points(self) -> np.ndarray:
        return np.array(self.trace) if self.trace else np.zeros((0, 3))
