"""Push the elbow and record the run

The compliance push of the paper's Extension 5: during the slow figure 8 a scripted 10 N lateral push at the
elbow joint for 0.5 s. The run is made twice, without and with the push, and the difference shows the null space:
under a task-space controller the elbow yields while the hand stays on its path. The pushed run is recorded to a
rerun .rrd (errors, joints, the arm in 3D, the push as an event), read back here, and opened in rerun's viewer with
the command printed at the end.

    python examples/03_push_and_record.py
    python examples/03_push_and_record.py --controller 1 --output stiff_elbow.rrd
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np

import opspace_lab as osl
from opspace_lab.record.reader import read_recording
from opspace_lab.studies.push import PUSH, TASK


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--controller", default="7", help="1-8 or a name (default 7: dynamical decoupling)")
    parser.add_argument("--preset", default="ideal", choices=list(osl.PRESETS))
    parser.add_argument("--duration", type=float, default=osl.get_task(TASK).duration, help="sim time [s]")
    parser.add_argument("--push-at", type=float, default=PUSH.start, help="when the push starts [s]")
    parser.add_argument("--output", default=None, help="the .rrd to write (default elbow_push_c<K>.rrd)")
    args = parser.parse_args(argv)
    if not 0 <= args.push_at < args.duration - PUSH.duration:
        parser.error(f"--push-at {args.push_at:g} s: the {PUSH.duration:g} s push must start at 0 s or later "
                     f"and end before the run's {args.duration:g} s")
    push = dataclasses.replace(PUSH, start=args.push_at)  # 10 N along +x at the elbow joint (body R_EB)
    path = Path(args.output or f"elbow_push_c{osl.controller_info(args.controller).number}.rrd")
    if path.suffix != ".rrd":
        parser.error(f"--output {path}: a rerun recording's name ends in .rrd")
    try:
        free = osl.run_experiment(TASK, controller=args.controller, preset=args.preset, duration=args.duration)
        pushed = osl.run_experiment(TASK, controller=args.controller, preset=args.preset, duration=args.duration,
                                    push=push, record=path)
    except ValueError as err:  # an unknown controller: named with the allowed ones
        parser.error(str(err))
    if free.diverged or pushed.diverged:
        print(f"DIVERGED    {free.message or pushed.message}")
        return 1
    info = osl.controller_info(pushed.controller)
    after = pushed.t >= push.start
    d_elbow = np.linalg.norm(pushed.elbow - free.elbow, axis=1)[after]  # null-space compliance
    d_hand = np.linalg.norm(pushed.p - free.p, axis=1)[after]  # task-space rejection
    print(f"controller  {info.number}: {info.label}, preset {pushed.preset}")
    print(f"push        {np.linalg.norm(push.force):.1f} N at {push.body} from {push.start:.2f} s for "
          f"{push.duration:.2f} s; applied peak {np.linalg.norm(pushed.push_force, axis=1).max():.1f} N")
    print(f"peak elbow displacement  {1e3 * d_elbow.max():.2f} mm")
    print(f"peak hand deviation      {1e3 * d_hand.max():.2f} mm")
    print(f"RMS position error       {1e3 * pushed.rms_position:.3f} mm pushed, {1e3 * free.rms_position:.3f} mm "
          "free")
    rec = read_recording(path, entities=("/errors/position", "/perturbation/force"))
    t_err, _ = rec.series["/errors/position"]
    t_push, _ = rec.series.get("/perturbation/force", (np.zeros(0), None))
    pushes = [f"{text} at {t:.3f} s" for t, _, text in rec.events if text.startswith("push")]
    print(f"recorded    {len(t_err)} rows of /errors/position ({pushed.control_steps} control steps), "
          f"{len(t_push)} rows of /perturbation/force, finalised: {rec.finalised}")
    print(f"events      {'; '.join(pushes)}")
    print(f"open it with:  rerun {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
