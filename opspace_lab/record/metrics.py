"""The one RMS error of the lab: Table 1's and Table 2's measure, for a run, a recording's summary and the live
leaderboard alike (numpy only: light to import).

    rms(e)      sqrt(mean_i |e_i|^2) of N errors e_i (rows of an (N, d) array): e = p_d - p [m] for Table 1,
                e = e_o of eq. (72) for Table 2
    RunningRms  the same over rows that arrive in batches (a recording's rows, a live task cycle), without
                keeping them: the sum of |e_i|^2 and N
"""

from __future__ import annotations

import numpy as np


def _squares(e) -> np.ndarray:
    """(N,) |e_i|^2 of (N, d) errors (or (N,) scalar errors)."""
    e = np.asarray(e, dtype=float)
    if e.ndim == 1:
        e = e[:, None]
    if e.ndim != 2:
        raise ValueError(f"errors must be an (N, d) array, got shape {e.shape}")
    return np.sum(e**2, axis=1)


def rms(e) -> float:
    """sqrt(mean_i |e_i|^2) of the rows e_i of an (N, d) array of errors; nan for no rows."""
    s = _squares(e)
    return float(np.sqrt(np.mean(s))) if len(s) else float("nan")


class RunningRms:
    """rms() over rows given in batches: add(e) takes (K, d) errors; `value` is the RMS of all rows so far."""

    def __init__(self):
        self.total = 0.0  # sum of |e_i|^2
        self.count = 0  # rows

    def add(self, e) -> None:
        s = _squares(e)
        self.total += float(np.sum(s))
        self.count += len(s)

    @property
    def value(self) -> float:
        """sqrt(total / count); nan before any row."""
        return float(np.sqrt(self.total / self.count)) if self.count else float("nan")


__all__ = ["RunningRms", "rms"]
