"""The `opspace-lab` command line."""

from __future__ import annotations

import argparse
import json
import signal
import sys

from .controllers import CONTROLLERS
from .experiment import PRESETS, run_experiment
from .tasks import TASKS


def _controllers_help() -> str:
    return "; ".join(f"{i.number} = {i.name}" for i in CONTROLLERS.values())


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="opspace-lab",
        description="Operational space control lab (Nakanishi et al., IJRR 2008) on the simulated Sarcos Master Arm.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run one benchmark task under one controller and print its errors")
    run.add_argument("--task", default="figure8_slow", choices=list(TASKS), help="benchmark task (Section 6.1)")
    run.add_argument("--controller", default="5", help=f"controller, by number or name: {_controllers_help()}")
    run.add_argument("--preset", default="ideal", choices=list(PRESETS), help="plant/model preset")
    run.add_argument("--gains", default=None, choices=("high", "low"), help="gain setting (default: the task's)")
    run.add_argument("--params", default=None, help="controller model: exact, sl_identified or a parameter file")
    run.add_argument("--control-rate", type=float, default=None, help="controller rate [Hz], divides 1080")
    run.add_argument("--seed", type=int, default=0)
    run.add_argument("--json", action="store_true", help="print the result as JSON")
    run.add_argument("--record", nargs="?", const="recordings", default=None, metavar="DIR",
                     help="write a rerun recording to DIR (default ./recordings) or to a path ending in .rrd")
    run.set_defaults(func=cmd_run)

    ins = sub.add_parser("inspect", help="print a recorded run's settings and summary metrics")
    ins.add_argument("recording", help="a .rrd file written by the lab")
    ins.set_defaults(func=cmd_inspect)

    cmp = sub.add_parser("compare", help="tabulate recorded runs of one task and merge them into one recording")
    cmp.add_argument("recordings", nargs="+", help=".rrd files written by the lab, all of the same task")
    cmp.add_argument("-o", "--output", default=None, help="write the merged recording here (.rrd)")
    cmp.set_defaults(func=cmd_compare)
    return parser


def cmd_run(args) -> int:
    from .gains import paper_gains
    from .tasks import get_task

    gains = None
    if args.gains is not None:
        gains = paper_gains(args.controller, args.gains)
    res = run_experiment(args.task, controller=args.controller, preset=args.preset, seed=args.seed, gains=gains,
                         params=args.params, control_rate=args.control_rate, record=args.record or False)
    if args.json:
        print(json.dumps(res.summary() | {"settings": res.settings}, indent=2))
        return 0
    info = CONTROLLERS[res.controller]
    print(f"task        {res.task} ({get_task(res.task).label})")
    print(f"controller  {info.number}: {info.label}")
    print(f"preset      {res.preset} (controller model: {res.settings['params']})")
    if res.diverged:
        print(f"DIVERGED    {res.message}")
    else:
        print(f"RMS position error     {res.rms_position:.6f} m")
        if res.rms_orientation is not None:
            print(f"RMS orientation error  {res.rms_orientation:.6f} (norm of eq. (72))")
    print(f"saturated   {res.saturated} control steps")
    if res.recording:
        print(f"recording   {res.recording}")
    return 0


def cmd_inspect(args) -> int:
    from .replay import inspect_text, read_recording

    print(inspect_text(read_recording(args.recording)))
    return 0


def cmd_compare(args) -> int:
    from .replay import compare

    table, out = compare(args.recordings, args.output)
    print(table)
    if out:
        print(f"merged recording: {out}")
    return 0


def _terminate(signum, frame):
    """SIGTERM ends the command like Ctrl-C does, so that open recordings are finalised."""
    raise SystemExit(128 + signum)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    signal.signal(signal.SIGTERM, _terminate)
    try:
        return args.func(args)
    except ValueError as err:
        print(f"opspace-lab: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
