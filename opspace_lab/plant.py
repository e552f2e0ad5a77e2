"""What makes the simulated arm "real": the plant presets and their effects (Sections 5, 6.2 and 7).

The paper's controllers, all equal in its simulator, separated on the robot because of model error, noisy
numerical derivatives and actuator dynamics. A `Preset` fixes each of those effects from a documented source
(README, "Presets"); the knobs `model_error`, `payload`, `control_rate` and `sensor_noise` change one on top.

    Sensing    q + noise -> 2nd-order Butterworth (SL's SensorFilter.cf: 4 % of Nyquist); q-dot by backward
               difference of the noisy q, filtered the same way (SL has no velocity sensors on this arm)
    Actuator   first-order lag of the applied torque behind the (clipped) command
    delay      the torque computed from tick k's measurements is applied from tick k + 1
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, replace

import numpy as np

from .filters import Butterworth2
from .sim import PHYSICS_RATE


@dataclass(frozen=True)
class Preset:
    """A plant and the controller's model of it. Every value's source is in the README's preset table."""

    name: str
    model_params: str  # the controller model's parameter set ("exact" = the plant's own)
    plant_params: str | None = None  # None: the MJCF's inertials; else a set of params/, made physically valid
    plant_friction: str | None = None  # a set of params/ whose viscous and Coulomb friction the plant's joints get
    sensor_noise: float = 0.0  # [rad] std of the joint angle noise
    filter_cutoff: float | None = None  # Butterworth cutoff as a fraction of the Nyquist rate; None = no filter
    actuator_tau: float = 0.0  # [s] first-order lag of the applied torque
    delay: int = 0  # control ticks between measurement and the torque it produces
    derivative_cutoff: float | None = None  # [Hz] low-pass on the controllers' numerical derivatives
    control_rate: float = PHYSICS_RATE  # [Hz]
    model_error: float = 0.0  # relative error of the controller model's inertial parameters (seeded)
    payload: float = 0.0  # [kg] a point mass at the hand, in the plant only

    def with_knobs(self, **knobs) -> "Preset":
        """This preset with some knobs set (None = keep). Unknown knobs are an error."""
        unknown = set(knobs) - set(KNOBS)
        if unknown:
            raise ValueError(f"unknown knob(s) {sorted(unknown)}; allowed: {', '.join(KNOBS)}")
        changes = {k: float(v) for k, v in knobs.items() if v is not None}
        for k, v in changes.items():
            if not np.isfinite(v) or v < 0 or (k == "control_rate" and v == 0):
                raise ValueError(f"knob {k} must be a finite number {'> 0' if k == 'control_rate' else '>= 0'}, got {v}")
        if changes.get("model_error", 0) > 1:
            raise ValueError(f"knob model_error is a relative error in [0, 1], got {changes['model_error']}")
        return replace(self, **changes)


KNOBS = ("model_error", "payload", "control_rate", "sensor_noise")

PRESETS = {
    "ideal": Preset("ideal", model_params="exact"),
    "sarcos": Preset(
        "sarcos",
        model_params="sl_identified",  # what SL's controllers used on the robot
        plant_params="sl_jan2012_constrained",  # SL's other identification of Jan 2012: M(q) 8 % (max 13 %) apart
        plant_friction="sl_oct2011_matlab",  # the older set's realistic friction (viscous 0.03-0.23 N m s/rad)
        sensor_noise=1.8e-4,  # [rad] quantisation of a 12-bit reading over the ~2.5 rad joint range (LSB/sqrt(12))
        filter_cutoff=0.04,  # SensorFilter.cf: 4 % of Nyquist for q, qd (21.6 Hz at 1080 Hz)
        actuator_tau=0.001,  # [s] hydraulic torque-loop lag; see README for how it was fixed
        derivative_cutoff=10.8,  # [Hz] SensorFilter.cf: accelerations at 2 % of Nyquist (10.8 Hz at 1080 Hz)
        delay=1,  # one task-servo tick
        control_rate=540.0,  # SL_user.h: task servo at 540 Hz
    ),
}


def get_preset(name: str) -> Preset:
    if isinstance(name, Preset):
        return name
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; allowed: {', '.join(PRESETS)}")
    return PRESETS[name]


class Sensing:
    """Joint sensing at the physics rate: what the controller is told q and q-dot are."""

    def __init__(self, preset: Preset, n: int, dt: float, rng: np.random.Generator):
        self.sigma = preset.sensor_noise
        self.dt = dt
        self.rng = rng
        self.n = n
        self.ideal = self.sigma == 0.0 and preset.filter_cutoff is None
        self.f_q = Butterworth2(preset.filter_cutoff, n) if preset.filter_cutoff else None
        self.f_qd = Butterworth2(preset.filter_cutoff, n) if preset.filter_cutoff else None
        self.q_prev = np.zeros(n)
        self.reading = np.zeros(n)  # the last joint angle reading, noise included (what a log of the robot holds)

    def reset(self, q: np.ndarray, qd: np.ndarray) -> None:
        self.q_prev = q.copy()
        if self.f_q:
            self.f_q.reset(q)
            self.f_qd.reset(qd)

    def measure(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.ideal:
            self.reading = q
            return q, qd
        q_noisy = self.reading = q + self.sigma * self.rng.standard_normal(self.n) if self.sigma else q
        qd_raw = (q_noisy - self.q_prev) / self.dt  # backward difference, as SL differentiates its sensors
        self.q_prev = q_noisy
        if self.f_q is None:
            return q_noisy, qd_raw
        return self.f_q(q_noisy), self.f_qd(qd_raw)


class DelayLine:
    """The preset's delay: the command computed at control tick k is applied from tick k + delay. Its first
    command also fills the line (the arm was being held at it)."""

    def __init__(self, delay: int):
        self.delay = delay
        self.pending: deque = deque()
        self.started = False

    def __call__(self, tau_new: np.ndarray) -> np.ndarray:
        if not self.started:
            self.pending.extend([tau_new] * self.delay)
            self.started = True
        self.pending.append(tau_new)
        return self.pending.popleft()


class Actuator:
    """First-order lag of the applied torque: tau' = (tau_cmd - tau) / T, discretised exactly per step."""

    def __init__(self, tau_time: float, n: int, dt: float):
        self.k = 1.0 - np.exp(-dt / tau_time) if tau_time > 0 else 1.0
        self.tau = np.zeros(n)

    def reset(self, tau: np.ndarray) -> None:
        self.tau = np.array(tau, dtype=float)

    def __call__(self, tau_cmd: np.ndarray) -> np.ndarray:
        if self.k == 1.0:
            return tau_cmd
        self.tau = self.tau + self.k * (tau_cmd - self.tau)
        return self.tau


@dataclass(frozen=True)
class Push:
    """A scripted push on the plant: `force` [N] (world frame) at a point fixed on `body` (`point`, body frame
    [m]) during [start, start + duration) of sim time [s]."""

    body: str
    point: tuple[float, float, float]
    force: tuple[float, float, float]
    start: float
    duration: float

    def active(self, t: float) -> bool:
        return self.start <= t < self.start + self.duration
