"""Between the controller and the joints: the preset's delay and the actuator's first-order lag."""

from __future__ import annotations

from collections import deque

import numpy as np
from numba import njit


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
        """The applied torque after this step's lag (a buffer the next call overwrites)."""
        if self.k == 1.0:
            return tau_cmd
        return _lag(self.tau, self.k, tau_cmd)


@njit(cache=True, nogil=True)
def _lag(tau, k, tau_cmd):
    """tau += k (tau_cmd - tau), in place."""
    for i in range(tau.shape[0]):
        tau[i] = tau[i] + k * (tau_cmd[i] - tau[i])
    return tau
