"""Between the controller and the joints: the preset's delay and the actuator's first-order lag."""

from __future__ import annotations

from collections import deque

import numpy as np
from numba import njit

from .simulation import clip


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
    """The command clipped to the DAC's range (tau_max), then the first-order lag of the applied torque behind it:
    tau' = (tau_cmd - tau) / T, discretised exactly per step."""

    def __init__(self, tau_time: float, n: int, dt: float, tau_max: np.ndarray | None = None):
        """tau_max (n,) [N m]: the DAC's range (None: unlimited)."""
        self.k = 1.0 - np.exp(-dt / tau_time) if tau_time > 0 else 1.0
        self.tau_max = np.full(n, np.inf) if tau_max is None else np.asarray(tau_max, dtype=float)
        self.tau = np.zeros(n)
        self.saturated = False  # whether the last command was clipped

    def reset(self, tau: np.ndarray) -> None:
        """Start at the torque tau (clipped), in place (the compiled step reads this buffer: run.kernel)."""
        self.tau[:] = np.clip(tau, -self.tau_max, self.tau_max)

    def __call__(self, tau_cmd: np.ndarray) -> np.ndarray:
        """The applied torque after this step (a buffer the next call overwrites)."""
        self.saturated = _clip_lag(self.tau, self.k, tau_cmd, self.tau_max)
        return self.tau


@njit(cache=True, nogil=True)
def _clip_lag(tau, k, tau_cmd, tau_max) -> bool:
    """tau += k (clip(tau_cmd) - tau), in place; whether the command was clipped."""
    saturated = False
    for i in range(tau.shape[0]):
        c, clipped = clip(tau_cmd[i], tau_max[i])
        saturated |= clipped
        tau[i] = c if k == 1.0 else tau[i] + k * (c - tau[i])
    return saturated
