"""Three arms stepped headless

The browser lab's own `Lab`, without a browser: three of the paper's controllers side by side on one sim clock,
the same task, the same scripted elbow push at the same instant, stepped in sim time as fast as the machine goes.
Commands are what the GUI would post (`opspace_lab.live.commands`); the leaderboard is the lab's live Table 1,
the RMS hand error over the last whole task cycle. Under `ideal` every controller tracks to a few millimetres
(controller 5's residual is eq. (48)); the push shows whose null space gives way.

    python examples/06_three_arms_headless.py
    python examples/06_three_arms_headless.py --controllers 1 5 6 --task figure8_fast --seconds 8
"""

from __future__ import annotations

import argparse

import numpy as np

import opspace_lab as osl
from opspace_lab.live import commands
from opspace_lab.live.lab import Lab

STEPS = 54  # physics steps a tick (0.05 s at 1080 Hz), as the live lab's thread would take them


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--controllers", nargs=3, default=["1", "5", "6"], help="three controllers, 1-8 or names")
    parser.add_argument("--task", default="figure8_fast", choices=list(osl.TASKS))
    parser.add_argument("--seconds", type=float, default=6.0, help="sim time [s] (a figure 8 cycle counts "
                                                                  "from t = 2 s: give at least 4.5)")
    parser.add_argument("--push-at", type=float, default=3.0, help="the scripted elbow push [s] (negative: none)")
    args = parser.parse_args(argv)
    if not args.seconds > 0:
        parser.error(f"--seconds must be > 0, got {args.seconds}")
    try:
        lab = Lab(osl.load_robot(), args.controllers, recordings=None)
    except ValueError as err:
        parser.error(str(err))
    lab.post(commands.SetTask(args.task))
    elbow0 = [a.runner.sim.elbow_position() for a in lab.arms]
    peak = np.zeros(len(lab.arms))  # the elbow's largest displacement after the push [m]
    pushed = args.push_at < 0
    while lab.t < args.seconds:
        if not pushed and lab.t >= args.push_at:
            lab.post(commands.Push(arm=commands.EVERY_ARM))
            elbow0, pushed = [a.runner.sim.elbow_position() for a in lab.arms], True
        lab.tick(STEPS)
        if pushed and args.push_at >= 0:
            now = [a.runner.sim.elbow_position() for a in lab.arms]
            peak = np.maximum(peak, [np.linalg.norm(e - e0) for e, e0 in zip(now, elbow0)])
    snap = lab.snapshot()
    lab.stop()
    print(f"{args.task}, preset ideal, {snap.t:.2f} s of sim time on one clock")
    print(" rank  arm  controller              RMS over the last cycle  elbow after the push")
    for rank, (i, c, rms) in enumerate(snap.status.leaderboard, start=1):
        name = osl.CONTROLLERS[c].name
        shown = "(no whole cycle yet)" if rms is None else f"{1000 * rms:8.3f} mm"
        print(f" {rank:>4}  {i + 1:>3}  {c} {name:<20}  {shown:>22}  {1000 * peak[i]:8.2f} mm")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
