"""Joint sensing at the physics rate: what the controller is told q and q-dot are (preset `sensor_noise`,
`filter_cutoff`; see the presets table of docs/results.md for their sources)."""

from __future__ import annotations

import numpy as np
from numba import njit

from ..model.compiled import refresh
from ..model.filters import _biquad, butterworth2
from .presets import Preset

NOISE_BLOCK = 1080  # rows of joint noise drawn at once (the same stream as one draw per step)


class Sensing:
    """Joint sensing at the physics rate: what the controller is told q and q-dot are.

    q + noise -> second-order Butterworth (SL's SensorFilter.cf); q-dot is the backward difference of the noisy
    q, filtered the same way (the arm has no velocity sensors). Without noise and filter the readings are exact.
    `measure` returns buffers that the next call overwrites (without noise and filter: its own arguments)."""

    def __init__(self, preset: Preset, n: int, dt: float, rng: np.random.Generator):
        self.sigma = preset.sensor_noise
        self.dt = dt
        self.rng = rng
        self.n = n
        self.ideal = self.sigma == 0.0 and preset.filter_cutoff is None
        # conf: sigma, dt, filtered, b0 b1 b2 a1 a2 (the filter's coefficients)
        self.conf = np.zeros(8)
        self.conf[0:3] = self.sigma, dt, preset.filter_cutoff is not None
        if preset.filter_cutoff:
            self.conf[3:6], self.conf[6:8] = butterworth2(preset.filter_cutoff)
        # mem: the previous noisy q, then the q filter's input and output histories, then the q-dot filter's
        self.mem = np.zeros((9, n))
        self.out = np.zeros((3, n))  # q, q-dot as measured, and the raw joint angle reading (noise included)
        self._measured = (self.out[0], self.out[1])
        self.noise = np.zeros((NOISE_BLOCK, n))  # the drawn block of joint noise, refilled in place (refill)
        self._row = NOISE_BLOCK  # the next row of it to read (none drawn yet)

    @property
    def reading(self) -> np.ndarray:
        """The last joint angle reading, noise included (what a log of the robot holds)."""
        return self.out[2]

    def reset(self, q: np.ndarray, qd: np.ndarray) -> None:
        """Start at rest at (q, qd): no start-up transient of the filters."""
        self.mem[0] = q
        self.mem[1:5] = q
        self.mem[5:9] = qd

    def refill(self) -> None:
        """The next NOISE_BLOCK rows of joint noise, drawn into `noise` in place (the same stream as fresh arrays);
        the compiled step (run.kernel.sense_stage) reads the same block."""
        self.rng.standard_normal(out=self.noise)
        self._row = 0

    def measure(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.ideal:  # exact readings: q and qd themselves
            self.out[2] = q
            return q, qd
        if self.sigma:
            if self._row == NOISE_BLOCK:
                self.refill()
            row = self.noise[self._row]
            self._row += 1
        else:
            row = self.mem[0]  # unread
        sense(q, qd, row, self.mem, self.conf, self.out)
        return self._measured


@njit(cache=True, nogil=True)
def sense(q, qd, noise, mem, conf, out):
    """One reading (Sensing): out[0], out[1] the measured q, q-dot; out[2] the noisy angle reading."""
    sigma, dt, filtered = conf[0], conf[1], conf[2]
    for i in range(q.shape[0]):
        out[2, i] = q[i] + sigma * noise[i] if sigma != 0.0 else q[i]
        out[1, i] = (out[2, i] - mem[0, i]) / dt  # backward difference, as SL differentiates its sensors
    mem[0] = out[2]
    if not filtered:
        out[0] = out[2]
        return
    out[0] = _biquad(conf[3:6], conf[6:8], mem[1:3], mem[3:5], out[2])
    out[1] = _biquad(conf[3:6], conf[6:8], mem[5:7], mem[7:9], out[1])


refresh(__name__, "opspace_lab.model.filters")  # numba's cache follows these sources (model.compiled)
