"""The nine benchmark tasks of Section 6.1, as pure functions of time.

The patterns are compiled (numba) scalar functions of time: they run once per physics step.

All patterns lie in the vertical x-z plane of the base frame (x lateral, z up) and are centred on the robot's
task centre, Robot.task_center: the hand position at the default posture (the keyframe its descriptor,
robots/<name>/robot.toml, names), where every run starts. Our choices where the paper is silent (see
docs/controllers.md, "The nine tasks"):

* figure 8: x = W/2 sin(2 phi), z = H/2 sin(phi), W = H = 0.225 m. The run begins at rest with a one-period
  ramp of the phase rate (a minimum-jerk blend of phi-dot from 0 to 2 pi / T), so that the desired velocity and
  acceleration start at zero; the ramp ends at the pattern's centre. Then two full cycles; RMS over those.
* star: eight directions 45 deg apart (starting straight up, clockwise), each a minimum-jerk movement of
  STAR_AMPLITUDE out from the centre and one back, 1 s (slow) or 0.5 s (fast) each; RMS over the whole star.
* step: the target jumps by 5 cm in +x at t = 0.5 s (a pure step: no velocity or acceleration feed-forward);
  RMS over the 2.5 s after the step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from ..model.compiled import refresh
from ..model.packed import A_D, P_D, QUAT_D, V_D
from .target import Target

FIGURE8_SIZE = 0.225  # [m] height and width (Section 6.1)
STAR_AMPLITUDE = 0.1  # [m] length of each pointing movement (our choice; the paper gives Fig. 2 only)
STEP_SIZE = 0.05  # [m] (Section 6.1)
STEP_TIME = 0.5  # [s] when the step command is given
STEP_WINDOW = 2.5  # [s] observed after the step
FIGURE8_CYCLES = 2  # measured cycles after the ramp



@njit(cache=True, nogil=True)
def min_jerk(tau: float) -> tuple[float, float, float]:
    """Hogan's minimum-jerk profile s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 and its first two derivatives in tau."""
    tau = min(max(tau, 0.0), 1.0)
    s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
    ds = 30.0 * tau**2 * (1.0 - tau) ** 2
    dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau)
    return s, ds, dds


@njit(cache=True, nogil=True)
def _ramped_phase(t: float, T: float) -> tuple[float, float, float]:
    """Warped time s(t) and its derivatives: s-dot rises from 0 to 1 over [0, T] as a minimum-jerk profile."""
    if t >= T:
        return 0.5 * T + (t - T), 1.0, 0.0
    tau = max(t, 0.0) / T
    s = T * (2.5 * tau**4 - 3.0 * tau**5 + tau**6)  # integral of the minimum-jerk profile
    sd, sdd_tau, _ = min_jerk(tau)
    return s, sd, sdd_tau / T


@njit(cache=True, nogil=True)
def _in_plane(x: float, z: float) -> np.ndarray:
    """The point (x, 0, z) of the task plane."""
    return np.array((x, 0.0, z))


@njit(cache=True, nogil=True)
def figure8_offset(t: float, period: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Offset from the centre [m], velocity and acceleration of the ramped figure 8."""
    s, sd, sdd = _ramped_phase(t, period)
    w = 2.0 * math.pi / period
    phi, phid, phidd = w * s, w * sd, w * sdd
    a, b = FIGURE8_SIZE / 2.0, FIGURE8_SIZE / 2.0
    s1, c1, s2, c2 = math.sin(phi), math.cos(phi), math.sin(2 * phi), math.cos(2 * phi)
    x = a * s2
    xd = 2 * a * c2 * phid
    xdd = -4 * a * s2 * phid**2 + 2 * a * c2 * phidd
    z = b * s1
    zd = b * c1 * phid
    zdd = -b * s1 * phid**2 + b * c1 * phidd
    return _in_plane(x, z), _in_plane(xd, zd), _in_plane(xdd, zdd)


@njit(cache=True, nogil=True)
def star_offset(t: float, movement: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Out-and-back minimum-jerk pointing movements in eight directions, `movement` seconds each."""
    k = int(min(max(t, 0.0) // movement, 15))
    tau = (t - k * movement) / movement
    angle = math.pi / 2 - (k // 2) * math.pi / 4
    ux, uz = math.cos(angle), math.sin(angle)
    s, ds, dds = min_jerk(tau)
    if k % 2 == 1:  # the movement back to the centre
        s, ds, dds = 1.0 - s, -ds, -dds
    p, v, a = STAR_AMPLITUDE * s, STAR_AMPLITUDE * ds / movement, STAR_AMPLITUDE * dds / movement**2
    return _in_plane(p * ux, p * uz), _in_plane(v * ux, v * uz), _in_plane(a * ux, a * uz)


@njit(cache=True, nogil=True)
def step_offset(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return _in_plane(STEP_SIZE if t >= STEP_TIME else 0.0, 0.0), np.zeros(3), np.zeros(3)


HOLD_PATTERN, FIGURE8, STAR, STEP = 0, 1, 2, 3  # Task.pattern


@njit(cache=True, nogil=True)
def pattern_offset(pattern: int, param: float, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The offset, velocity and acceleration of a pattern at task time t; param: the figure 8's period or the
    star's movement time [s]."""
    if pattern == FIGURE8:
        return figure8_offset(t, param)
    if pattern == STAR:
        return star_offset(t, param)
    if pattern == STEP:
        return step_offset(t)
    return np.zeros(3), np.zeros(3), np.zeros(3)


@njit(cache=True, nogil=True)
def target_vector(pattern: int, param: float, t: float, center, quat, orientation: bool, out) -> None:
    """The packed target (Target.vector(), model.packed.TARGET) of a task at task time t into `out`: center +
    offset, its velocity and acceleration, and for an orientation task the held start orientation quat
    (omega = 0)."""
    dp, v, a = pattern_offset(pattern, param, t)
    out[:] = 0.0
    p_d, v_d, a_d = out[P_D], out[V_D], out[A_D]
    for i in range(3):
        p_d[i], v_d[i], a_d[i] = center[i] + dp[i], v[i], a[i]
    if orientation:
        out[QUAT_D] = quat


@dataclass(frozen=True)
class Task:
    """A benchmark task: `target(t, center, quat)` is the desired hand motion at sim time t [s]."""

    name: str
    number: int  # the paper's experiment number (Section 6.1)
    label: str
    duration: float  # [s]
    window: tuple[float, float]  # [s] interval over which the RMS errors are taken
    setting: str  # task-space gain setting, "high" or "low"
    orientation: bool  # position + orientation (m = 6) or position only (m = 3)
    pattern: int  # HOLD_PATTERN, FIGURE8, STAR or STEP
    param: float = 0.0  # the figure 8's period or the star's movement time [s]
    loop: bool = False  # in the live lab, restart when done (the star); the figure 8 cycles by itself

    @property
    def m(self) -> int:
        """Task dimension: 3 (position) or 6 (position and orientation)."""
        return 6 if self.orientation else 3

    def offset(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Offset from the centre [m], velocity and acceleration at task time t [s]."""
        return pattern_offset(self.pattern, self.param, t)

    def target(self, t: float, center: np.ndarray, quat: np.ndarray) -> Target:
        """quat: the hand's start orientation (a unit quaternion, w x y z), held by the orientation tasks."""
        dp, v, a = self.offset(t)
        return Target.of_task(center + dp, v, a, quat if self.orientation else None)

    def vector_into(self, out: np.ndarray, t: float, center: np.ndarray, quat: np.ndarray) -> None:
        """target(t, center, quat).vector() written into out (19,): the runner's per-step form."""
        target_vector(self.pattern, self.param, t, center, quat, self.orientation, out)


def _figure8(name, number, label, period, orientation):
    return Task(
        name, number, label, period * (1 + FIGURE8_CYCLES), (period, period * (1 + FIGURE8_CYCLES)), "high",
        orientation, FIGURE8, period,
    )


def _star(name, number, label, movement, setting):
    return Task(name, number, label, 16 * movement, (0.0, 16 * movement), setting, False, STAR, movement,
                loop=True)


TASKS: dict[str, Task] = {
    t.name: t
    for t in (
        _figure8("figure8_slow", 1, "Figure 8 (slow)", 4.0, False),
        _figure8("figure8_fast", 2, "Figure 8 (fast)", 2.0, False),
        _star("star_slow_high", 3, "Star (slow, high gain)", 1.0, "high"),
        _star("star_fast_high", 4, "Star (fast, high gain)", 0.5, "high"),
        _star("star_slow_low", 5, "Star (slow, low gain)", 1.0, "low"),
        _star("star_fast_low", 6, "Star (fast, low gain)", 0.5, "low"),
        _figure8("figure8_orient_slow", 7, "Figure 8 w/ orient (slow)", 4.0, True),
        _figure8("figure8_orient_fast", 8, "Figure 8 w/ orient (fast)", 2.0, True),
        Task("step", 9, "Step response", STEP_TIME + STEP_WINDOW, (STEP_TIME, STEP_TIME + STEP_WINDOW), "high",
             False, STEP),
    )
}


# The live lab's tenth choice: hold the start pose (push the arm around and watch the null space).
HOLD = Task("hold", 0, "Hold pose", 10.0, (0.0, 10.0), "high", False, HOLD_PATTERN)


def get_task(name: str) -> Task:
    if isinstance(name, Task):
        return name
    if name == "hold":
        return HOLD
    if name not in TASKS:
        raise ValueError(f"unknown task {name!r}; allowed: {', '.join(TASKS)} (or hold)")
    return TASKS[name]


refresh(__name__, "opspace_lab.model.packed")  # numba's cache follows the target's layout (model.compiled)
