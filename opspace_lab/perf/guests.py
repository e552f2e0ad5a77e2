"""`python -m opspace_lab.perf guests`: a live lab of controller 5 beside a law that misbehaves at t = AFTER s (it
sleeps, blocks, loops, exits, quits, crashes, allocates without end, computes too long each step), in real time in
the lab's own thread: the sim time from the misbehaviour to the law's replacement by controller 5, the longest the
lab's clock stood still (the wait on the guest), and the lab's real-time factor (the other arm's clock) from 0.5 s
before the misbehaviour to `seconds` after."""

from __future__ import annotations

import os
import time
from pathlib import Path

AFTER = 1.0  # [s] of sim time the laws behave first
LAWS = Path(__file__).resolve().with_name("misbehaving_laws.py")  # the laws, by their class names
NAMES = ("Sleeps", "Blocks", "Loops", "Exits", "Interrupts", "Quits", "Crashes", "Allocates", "Nan", "Slow")


def misbehaving(names=NAMES, seconds: float = 3.0) -> list[dict]:
    """One lab per law, each in real time: the figures of this module's docstring."""
    import opspace_lab as osl
    from opspace_lab.control.external import parse_law
    from opspace_lab.live.lab import Lab

    os.environ["BAD_LAW_AFTER"] = repr(AFTER)
    robot, rows = osl.load_robot(), []
    for name in names:
        lab = Lab(robot, (5, parse_law(f"{LAWS}:{name}")), recordings=None)
        lab.start()
        samples, t_bad, t_replaced = [], None, None  # (wall, sim)
        end = time.monotonic() + 60.0
        while time.monotonic() < end:
            now, t = time.monotonic(), lab.t
            samples.append((now, t))
            if t_bad is None and t >= AFTER:
                t_bad = now
            if t_replaced is None and lab.arms[1].settings.controller == 5:
                t_replaced = now
            if t_replaced is not None and now > t_replaced + seconds:
                break
            time.sleep(0.002)
        lab.stop()
        replaced_at = lab.arms[1].started if t_replaced is not None else None  # the fallback's run began there
        walls = [w for w, _ in samples]
        moved = [w for (w, t), (_, t0) in zip(samples[1:], samples) if t != t0]
        gaps = [b - a for a, b in zip(moved, moved[1:])]
        window = [(w, t) for w, t in samples if t_bad is not None and t_bad - 0.5 <= w <= t_bad + seconds]
        rtf = (window[-1][1] - window[0][1]) / (window[-1][0] - window[0][0]) if len(window) > 1 else float("nan")
        rows.append({"law": name, "to_replacement_s": None if replaced_at is None else replaced_at - AFTER,
                     "longest_stall_s": max(gaps) if gaps else float("nan"), "rtf": rtf,
                     "notice": next((m for m in reversed(lab.messages) if name in m), ""),
                     "wall_s": walls[-1] - walls[0]})
    return rows
