"""Digital filters of the lab: SL's second-order Butterworth low-pass, for sensors and numerical derivatives."""

from __future__ import annotations

import numpy as np
from numba import njit


def butterworth2(cutoff: float) -> tuple[np.ndarray, np.ndarray]:
    """The coefficients b (3,) and a (a1, a2) of a second-order Butterworth low-pass at `cutoff` (a fraction of the
    Nyquist rate), by the bilinear transform with pre-warping."""
    if not 0 < cutoff < 1:
        raise ValueError(f"filter cutoff must be in (0, 1) of the Nyquist rate, got {cutoff}")
    K = np.tan(np.pi * cutoff / 2.0)
    norm = 1.0 + np.sqrt(2.0) * K + K * K
    return (np.array([K * K, 2 * K * K, K * K]) / norm,
            np.array([2.0 * (K * K - 1.0), 1.0 - np.sqrt(2.0) * K + K * K]) / norm)


class Butterworth2:
    """Second-order Butterworth low-pass per channel, by the bilinear transform with pre-warping.

    cutoff: fraction of the Nyquist rate (SL's convention), so fc = cutoff * fs / 2.
    """

    def __init__(self, cutoff: float, n: int):
        self.b, self.a = butterworth2(cutoff)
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
    return _biquad_into(b, a, xh, yh, x, np.empty_like(x))


@njit(cache=True, nogil=True, inline="always")
def _biquad_into(b, a, xh, yh, x, y):
    """_biquad's output into y (an array other than x); returns y."""
    for i in range(x.shape[0]):
        y[i] = b[0] * x[i] + b[1] * xh[0, i] + b[2] * xh[1, i] - a[0] * yh[0, i] - a[1] * yh[1, i]
        xh[1, i], xh[0, i] = xh[0, i], x[i]
        yh[1, i], yh[0, i] = yh[0, i], y[i]
    return y


class FilteredDerivative:
    """Backward difference (x - x_prev) / dt, low-passed by a Butterworth2 at `cutoff_hz` (None: unfiltered).

    What a real controller does with a numerical derivative of noisy signals (the paper's eq. (12), the J^+-dot
    of Hsu et al.'s controller): SL filters its accelerations at 2 % of the 1080 Hz servo's Nyquist rate.
    Zero on the first call after a reset, and after a change of dt or of x's size (a new task dimension).

    Its state is two arrays, for the compiled laws (derivative_step): `buffers(size, dt)` gives them.
    """

    def __init__(self, cutoff_hz: float | None):
        if cutoff_hz is not None and not (np.isfinite(cutoff_hz) and cutoff_hz > 0):
            raise ValueError(f"derivative filter cutoff must be a positive frequency [Hz] or None, got {cutoff_hz!r}")
        self.cutoff_hz = cutoff_hz
        self.reset()

    def reset(self) -> None:
        self.mem: np.ndarray | None = None
        self._key: tuple[int, float] | None = None

    def buffers(self, size: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """(mem, conf) of derivative_step for x of `size` values sampled every dt [s]."""
        if self._key != (size, dt):
            conf = np.zeros(7)
            if self.cutoff_hz is not None:
                nyquist = 0.5 / dt
                conf[0:3], conf[3:5] = butterworth2(min(self.cutoff_hz / nyquist, 0.99))
                conf[5] = 1.0
            self.mem, self.conf, self._key = np.zeros((5, size)), conf, (size, dt)
        assert self.mem is not None  # set with _key
        return self.mem, self.conf

    def __call__(self, x: np.ndarray, dt: float) -> np.ndarray:
        mem, conf = self.buffers(x.size, dt)
        return derivative_step(np.ascontiguousarray(x, dtype=float).ravel(), dt, mem, conf).reshape(x.shape)


@njit(cache=True, nogil=True, inline="always")
def derivative_step_into(x, dt, mem, conf, d, y):
    """One sample of FilteredDerivative: x (size,) flat; mem (5, size): x_prev, the filter's input history (2 rows)
    and output history (2 rows); conf (7,): b0 b1 b2 a1 a2 (butterworth2), filtered (1 or 0), started (1 or 0,
    set here). The first sample gives 0 and starts the filter at rest. d and y (size,): where the difference and
    the filter's output go; returns the derivative (d unfiltered, y filtered)."""
    if conf[6] == 0.0:
        d[:] = 0.0
        mem[:] = 0.0
        conf[6] = 1.0
    else:
        for i in range(x.shape[0]):
            d[i] = (x[i] - mem[0, i]) / dt
    mem[0] = x
    if conf[5] == 0.0:
        return d
    return _biquad_into(conf[0:3], conf[3:5], mem[1:3], mem[3:5], d, y)


@njit(cache=True, nogil=True)
def derivative_step(x, dt, mem, conf):
    """derivative_step_into on fresh arrays."""
    return derivative_step_into(x, dt, mem, conf, np.empty_like(x), np.empty_like(x))
