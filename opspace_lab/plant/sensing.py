"""Joint sensing at the physics rate: what the controller is told q and q-dot are (preset `sensor_noise`,
`filter_cutoff`; see the README's preset table for their sources)."""

from __future__ import annotations

import numpy as np

from ..model.filters import Butterworth2
from .presets import Preset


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
