"""Digital filters of the lab: SL's second-order Butterworth low-pass, for sensors and numerical derivatives."""

from __future__ import annotations

import numpy as np
from numba import njit


class Butterworth2:
    """Second-order Butterworth low-pass per channel, by the bilinear transform with pre-warping.

    cutoff: fraction of the Nyquist rate (SL's convention), so fc = cutoff * fs / 2.
    """

    def __init__(self, cutoff: float, n: int):
        if not 0 < cutoff < 1:
            raise ValueError(f"filter cutoff must be in (0, 1) of the Nyquist rate, got {cutoff}")
        K = np.tan(np.pi * cutoff / 2.0)
        norm = 1.0 + np.sqrt(2.0) * K + K * K
        self.b = np.array([K * K, 2 * K * K, K * K]) / norm
        self.a = np.array([2.0 * (K * K - 1.0), 1.0 - np.sqrt(2.0) * K + K * K]) / norm
        self.x = np.zeros((2, n))
        self.y = np.zeros((2, n))

    def reset(self, value: np.ndarray) -> None:
        """Start at rest at `value` (no start-up transient)."""
        self.x[:] = value
        self.y[:] = value

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return _biquad(self.b, self.a, self.x, self.y, np.ascontiguousarray(x, dtype=float))


@njit(cache=True, nogil=True)
def _biquad(b, a, xh, yh, x):
    """One step of y_k = b0 x_k + b1 x_k-1 + b2 x_k-2 - a1 y_k-1 - a2 y_k-2 per channel; shifts the histories
    xh, yh (2, n) in place."""
    y = np.empty_like(x)
    for i in range(x.shape[0]):
        y[i] = b[0] * x[i] + b[1] * xh[0, i] + b[2] * xh[1, i] - a[0] * yh[0, i] - a[1] * yh[1, i]
        xh[1, i], xh[0, i] = xh[0, i], x[i]
        yh[1, i], yh[0, i] = yh[0, i], y[i]
    return y


class FilteredDerivative:
    """Backward difference (x - x_prev) / dt, low-passed by a Butterworth2 at `cutoff_hz` (None: unfiltered).

    What a real controller does with a numerical derivative of noisy signals (the paper's eq. (12), the J^+-dot
    of Hsu et al.'s controller): SL filters its accelerations at 2 % of the 1080 Hz servo's Nyquist rate.
    Zero on the first call after a reset.
    """

    def __init__(self, cutoff_hz: float | None):
        if cutoff_hz is not None and not (np.isfinite(cutoff_hz) and cutoff_hz > 0):
            raise ValueError(f"derivative filter cutoff must be a positive frequency [Hz] or None, got {cutoff_hz!r}")
        self.cutoff_hz = cutoff_hz
        self.reset()

    def reset(self) -> None:
        self.prev = None
        self.filter = None
        self.dt = None

    def __call__(self, x: np.ndarray, dt: float) -> np.ndarray:
        if self.prev is None:
            self.prev = x
            d = np.zeros_like(x)
        else:
            d = (x - self.prev) / dt
            self.prev = x
        if self.cutoff_hz is None:
            return d
        if self.filter is None or self.dt != dt:
            nyquist = 0.5 / dt
            self.filter = Butterworth2(min(self.cutoff_hz / nyquist, 0.99), x.size)
            self.filter.reset(d.ravel())
            self.dt = dt
        return self.filter(d.ravel()).reshape(x.shape)
