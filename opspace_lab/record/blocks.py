"""The errors below the control rate with nothing lost that a comparison reads (issue 43): one row per block of
control steps, holding the block's first sample (x, y, z, |e|: what the viewer plots, at ERROR_RATE) and its
statistics (STATS: the smallest and largest |e|, the sum of |e|^2 and the steps), so that

    the RMS error of Tables 1 and 2, sqrt(mean_i |e_i|^2) over the control steps i of [lo, hi], is the sum of
        whole blocks' sums of squares over their steps (exact), where lo and hi are block starts: the writer
        starts a block at every event and at the window's bounds (cuts), besides every `every` steps, so the
        RMS over the run, its window and each interval between events is exact; and
    the envelope compare draws (each bin's smallest and largest error) keeps every peak and trough as recorded.

A bound that is not a block start (an arbitrary [lo, hi] asked by hand) takes the boundary block's share of its
steps at the block's mean square: within one block (at most `every` steps, 1/60 s) of exact at each end.
Pure numpy (light to import): the writer's side is Blocks, the reader's sums().
"""

from __future__ import annotations

import bisect

import numpy as np

STATS = ("min", "max", "sum_sq", "steps")  # the statistics of a block's |e| (its last column, NORM)
MIN, MAX, SUM_SQ, STEPS = range(4)


class Blocks:
    """Control-step rows in, whole blocks out. A block starts at every control step k with k % every == 0 (k the
    step's index from sim time 0, so that blocks align across runs and whole seconds are block starts), at each
    cut (cut(t): the first row at or after t) and at the first row; the last block is held until the next row
    shows it complete (at most every - 1 rows), or until flush()."""

    def __init__(self, every: int, rate: float, cuts=()):
        self.every, self.rate = int(every), float(rate)
        self.cuts: list[float] = sorted(float(c) for c in cuts)
        self._held: tuple | None = None  # (t, wall, [series...]) of the open block

    def cut(self, t: float) -> None:
        """A block starts at the first row at or after sim time t (an event). A t before the rows already given
        (an event told late) cuts at the next row given: its interval is then within a block of exact."""
        bisect.insort(self.cuts, float(t))

    def add(self, t: np.ndarray, wall: np.ndarray, series: list[np.ndarray]) -> tuple | None:
        """Rows (K,) at sim times t [s], their wall clock, and series (K, w) each (|e| last): the blocks now
        whole, as blocks(); None if none is."""
        if self._held is not None:
            ht, hw, hs = self._held
            t, wall = np.concatenate([ht, t]), np.concatenate([hw, wall])
            series = [np.concatenate([a, b]) for a, b in zip(hs, series)]
        if not len(t):
            return None
        start = np.rint(t * self.rate).astype(np.int64) % self.every == 0
        start[0] = True
        while self.cuts and self.cuts[0] <= t[-1] + 1e-9:
            start[int(np.searchsorted(t, self.cuts.pop(0) - 1e-9, "left"))] = True
        idx = np.flatnonzero(start)
        last = int(idx[-1])
        self._held = (t[last:].copy(), wall[last:].copy(), [np.array(s[last:]) for s in series])
        return _blocks(t, wall, series, idx[:-1], last) if len(idx) > 1 else None

    def flush(self) -> tuple | None:
        """The open block, whole or not (the run's end)."""
        if self._held is None or not len(self._held[0]):
            return None
        t, wall, series = self._held
        self._held = None
        return _blocks(t, wall, series, np.zeros(1, dtype=np.int64), len(t))


def _blocks(t, wall, series, starts: np.ndarray, end: int) -> tuple:
    """(t (B,), wall (B,), [(first samples (B, w), stats (B, 4)) per series]) of the blocks starting at rows
    `starts`, the last ending before row `end`."""
    steps = np.diff(np.append(starts, end)).astype(float)
    out = []
    for s in series:
        n = np.asarray(s[:end, -1], float)
        stats = np.column_stack([np.minimum.reduceat(n, starts), np.maximum.reduceat(n, starts),
                                 np.add.reduceat(n * n, starts), steps])
        out.append((np.array(s[starts], float), stats))
    return t[starts], wall[starts], out


def ends(t: np.ndarray, stats: np.ndarray, rate: float) -> np.ndarray:
    """The sim time [s] of each block's last control step."""
    return t + (stats[:, STEPS] - 1.0) / rate


def sums(t: np.ndarray, stats: np.ndarray, first: np.ndarray, rate: float, lo: float, hi: float
         ) -> tuple[float, int]:
    """(sum of |e_i|^2, steps) over the control steps in [lo, hi] (1 ns of slack, as a sample series' window),
    from blocks (t (B,) their starts, stats (B, 4), first (B,) the |e| of each block's first step): whole blocks
    exactly; a block cut by a bound: its first step alone exactly (a bound at a block start), else its share of
    steps at its mean square."""
    if not len(t):
        return 0.0, 0
    last = ends(t, stats, rate)
    a = int(np.searchsorted(t, lo - 1e-9, "left"))  # the first block starting in [lo, ...
    b = int(np.searchsorted(last, hi + 1e-9, "right"))  # ... and the blocks ending by hi
    total = float(np.sum(stats[a:b, SUM_SQ])) if b > a else 0.0
    steps = int(np.sum(stats[a:b, STEPS])) if b > a else 0
    for i in sorted({a - 1, b} - set(range(a, b))):  # the blocks a bound cuts
        if not 0 <= i < len(t):
            continue
        n = int(stats[i, STEPS])
        j0 = max(0, int(np.ceil((lo - t[i]) * rate - 1e-6)))
        j1 = min(n - 1, int(np.floor((hi - t[i]) * rate + 1e-6)))
        if j1 < j0:
            continue
        if j0 == 0 and j1 == 0:
            total += float(first[i]) ** 2
        elif j1 - j0 + 1 == n:
            total += float(stats[i, SUM_SQ])
        else:
            total += float(stats[i, SUM_SQ]) * (j1 - j0 + 1) / n
        steps += j1 - j0 + 1
    return total, steps


__all__ = ["Blocks", "STATS", "ends", "sums"]
