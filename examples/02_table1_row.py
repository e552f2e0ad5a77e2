"""One row of Table 1

One benchmark task under every built-in controller, beside the paper's row of Table 1 (RMS position error on the
robot, mean of three runs), with Spearman's rank correlation of the two orderings. In the `ideal` preset every
controller does far better than the paper's robot did ("all controllers do excellently" in simulation, Section 6):
the ordering appears with the `sarcos` preset's model error, sensing and actuator dynamics.

    python examples/02_table1_row.py
    python examples/02_table1_row.py --task star_fast_low --preset sarcos --seeds 0 1 2
"""

from __future__ import annotations

import argparse

import numpy as np

import opspace_lab as osl
from opspace_lab.studies.bench import PAPER_TABLE1, spearman


def table1_row(task: str, preset: str, seeds: list[int], duration: float | None) -> dict[int, float]:
    """controller -> RMS position error [m], the mean over seeds (inf where a run diverged, as bench does)."""
    row = {}
    for c in osl.CONTROLLERS:
        runs = [osl.run_experiment(task, controller=c, preset=preset, seed=s, duration=duration) for s in seeds]
        row[c] = float(np.mean([np.inf if r.diverged else r.rms_position for r in runs]))
    return row


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="figure8_slow", choices=list(PAPER_TABLE1))
    parser.add_argument("--preset", default="ideal", choices=list(osl.PRESETS))
    parser.add_argument("--seeds", type=int, nargs="+", default=[0], help="the paper averaged three runs")
    parser.add_argument("--duration", type=float, default=None, help="sim time [s] (default: the task's)")
    args = parser.parse_args(argv)
    try:
        row = table1_row(args.task, args.preset, args.seeds, args.duration)
    except ValueError as err:  # a duration <= 0, named
        parser.error(str(err))
    paper = PAPER_TABLE1[args.task]
    print(f"Table 1, {osl.get_task(args.task).label}: RMS position error [mm], preset {args.preset}, "
          f"seeds {' '.join(map(str, args.seeds))}")
    print("| controller | measured [mm] | paper, robot [mm] |\n|---|---|---|")
    for c, rms in row.items():
        print(f"| {c} {osl.CONTROLLERS[c].name} | {1e3 * rms:.3f} | "
              + (f"{1e3 * paper[c]:.1f} |" if c in paper else "- |"))  # "-": a controller the paper did not run
    ran = [c for c in row if c in paper]
    rho = spearman([row[c] for c in ran], [paper[c] for c in ran])
    print(f"Spearman rho (measured vs paper ordering): {'n/a' if np.isnan(rho) else f'{rho:+.2f}'}")
    best, theirs = min(row, key=row.get), min(paper, key=paper.get)
    print(f"best: {best} {osl.CONTROLLERS[best].name} ({1e3 * row[best]:.3f} mm); "
          f"paper's best: {theirs} {osl.CONTROLLERS[theirs].name}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
