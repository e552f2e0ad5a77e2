"""Run one experiment

One benchmark task (Section 6.1) under one of the paper's eight controllers on the simulated Sarcos Master Arm,
and the numbers of Tables 1 and 2: the RMS position error of the hand over the task's window and, for the
orientation tasks, the RMS of |e_o| of eq. (72); how many control steps hit a torque limit (the paper's
watchdog, Section 6) and how far the controller's model is from the plant. In the `ideal` preset (the model is
the plant's own) every controller tracks the slow figure 8 to a few millimetres or better.

    python examples/01_run_experiment.py
    python examples/01_run_experiment.py --task figure8_orient_slow --controller 7 --preset sarcos
"""

from __future__ import annotations

import argparse

import opspace_lab as osl


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="figure8_slow", choices=list(osl.TASKS))
    parser.add_argument("--controller", default="5", help="1-8 or a name, e.g. gauss")
    parser.add_argument("--preset", default="ideal", choices=list(osl.PRESETS))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--duration", type=float, default=None, help="sim time [s] (default: the task's)")
    args = parser.parse_args(argv)
    try:
        res = osl.run_experiment(args.task, controller=args.controller, preset=args.preset, seed=args.seed,
                                 duration=args.duration)
    except ValueError as err:  # an unknown controller, a duration <= 0: named with what is allowed
        parser.error(str(err))
    info = osl.controller_info(res.controller)
    task = osl.get_task(res.task)
    lo, hi = res.t[res.window][[0, -1]]
    print(f"task        {task.name} ({task.label}), {res.t[-1]:.2f} s of sim time")
    print(f"controller  {info.number}: {info.label}")
    print(f"preset      {res.preset} (the controller's model: {res.settings['params']})")
    if res.diverged:
        print(f"DIVERGED    {res.message}")
        return 1
    print(f"RMS position error     {1e3 * res.rms_position:.3f} mm over {lo:.2f}-{hi:.2f} s (Table 1)")
    if res.rms_orientation is not None:
        print(f"RMS orientation error  {res.rms_orientation:.5f} (|e_o| of eq. (72), Table 2)")
    print(f"peak position error    {1e3 * res.position_error.max():.3f} mm")
    print(f"saturated   {res.saturated} of {res.control_steps} control steps"
          + ("  INVALID: over 5 % at a torque limit" if res.invalid else ""))
    print(f"model vs plant  M(q) {100 * res.model_error_M:.2f} %, g(q) {100 * res.model_error_g:.2f} %")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
