"""Fork a recording

Read a recorded run back (opspace_lab.record.reader) and continue it from one of its instants: the recorded
joint positions and velocities at sim time T and the task's phase, with the pushes the recording received after
T applied again. Forked under its own controller and gains the run repeats the recording; forked under another
controller it shows what that one would have done from the same state and under the same push. The recording is
the one examples/03_push_and_record.py writes, whose push starts at 6 s.

    python examples/04_fork_a_recording.py elbow_push_c7.rrd --at 5.5 --controller 1
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import opspace_lab as osl
from opspace_lab.record.reader import read_recording
from opspace_lab.run.experiment import fork_start


def fork(path: Path, at: float, controller, duration: float | None, gains=None) -> osl.RunResult:
    """The run of `controller` from the state recorded at sim time `at`, for `duration` [s] (None: to the
    recording's end), with the pushes recorded after `at` (as `opspace-lab run --from PATH@AT`)."""
    start, settings, replay = fork_start(f"{path}@{at}")
    return osl.run_experiment(settings["task"], controller=controller, preset=settings["preset"],
                              seed=settings["seed"], gains=gains, duration=duration, start=start, replay=replay)


def _mm(e: np.ndarray) -> str:
    """RMS and peak of an error norm series [m], in mm."""
    return f"RMS {1e3 * np.sqrt(np.mean(e**2)):.3f} mm, peak {1e3 * e.max():.3f} mm"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("recording", nargs="?", default="elbow_push_c7.rrd", type=Path,
                        help="a .rrd of `run_experiment(record=...)` (default: 03's)")
    parser.add_argument("--at", type=float, default=5.5, help="sim time to fork from [s]")
    parser.add_argument("--controller", default="1", help="the controller to continue under: 1-8 or a name")
    parser.add_argument("--duration", type=float, default=None, help="[s] of the forks (default: to its end)")
    args = parser.parse_args(argv)
    if not args.recording.is_file():
        parser.error(f"{args.recording}: no such recording; make one with python examples/03_push_and_record.py")
    try:
        rec = read_recording(args.recording, entities=("/errors/position", "/perturbation/force"))
        s = rec.settings
        if s.get("knobs"):  # this example passes no knobs; `opspace-lab run --from` carries them
            parser.error(f"{args.recording} was run with knobs {s['knobs']}; fork it with opspace-lab run --from")
        same = fork(args.recording, args.at, s["controller"], args.duration, osl.Gains(**s["gains"]))
        other = fork(args.recording, args.at, args.controller, args.duration)
    except ValueError as err:  # not a lab recording, T outside it, an unknown controller: named
        parser.error(str(err))
    t_rec, e_rec = rec.series["/errors/position"]  # (K,), (K, 4): x, y, z, |p_d - p|, a block's first step (60 Hz)
    t0, t1 = same.t[0], min(same.t[-1], t_rec[-1])  # where the forks and the recording overlap
    on = (t_rec >= t0 - 1e-7) & (t_rec <= t1 + 1e-7)  # the recorded rows the forks run through
    k = np.rint((t_rec[on] - t0) * same.settings["physics_rate"]).astype(int)  # their rows in a fork's log
    e_rec, e_same = e_rec[on, -1], same.position_error[k]
    print(f"recording   {args.recording}: {s['task']} under controller {s['controller']}, preset {s['preset']}, "
          f"{t_rec[0]:.2f}-{t_rec[-1]:.2f} s, {len(rec.series.get('/perturbation/force', [()])[0])} push rows")
    print(f"fork        from {same.settings['forked_from']} to {same.t[-1]:.2f} s; the position error |p_d - p| "
          f"over {t0:.2f}-{t1:.2f} s:")
    print(f"  recorded, controller {s['controller']}      {_mm(e_rec)}")
    print(f"  fork under controller {same.controller}     {_mm(e_same)}   (its own gains: within "
          f"{1e3 * np.abs(e_same - e_rec).max():.4f} mm of the recording's)")
    print(f"  fork under controller {other.controller}     "
          + (f"DIVERGED {other.message}" if other.diverged else _mm(other.position_error[k])))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
