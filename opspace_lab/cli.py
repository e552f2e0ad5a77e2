"""The `opspace-lab` command line."""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from .control.catalog import CONTROLLERS  # a table of names: light

if TYPE_CHECKING:  # for the type checker only: the command line imports the heavy parts when a command runs
    from .plant.knobs import Knobs
    from .plant.presets import Preset, PushReplay

# The lab's models (pinocchio, MuJoCo, numba) are imported where a command needs them, so that `inspect` and
# `compare`, which only read files, start without them (about 135 MB less).


def _controllers_help() -> str:
    return "; ".join(f"{i.number} = {i.name}" for i in CONTROLLERS.values())


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"{v} must be at least 1")
    return v


def _port(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a port number") from None
    if not 1 <= v <= 65535:
        raise argparse.ArgumentTypeError(f"port {v} is out of range; allowed: 1 to 65535")
    return v


class _Parser(argparse.ArgumentParser):
    """An argument error is one line naming the value (exit 2), with where the help is, not the usage text."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())} (see {self.prog} --help)\n")


def _seconds(text: str) -> float:
    """A duration or time [s]: a finite number, at least 0."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds") from None
    if not math.isfinite(v) or v < 0:
        raise argparse.ArgumentTypeError(f"{text!r}: allowed a finite number of seconds, at least 0")
    return v


def _rate(text: str) -> float:
    """A rate [1/s]: a finite number above 0."""
    v = _seconds(text)
    if v <= 0:
        raise argparse.ArgumentTypeError(f"{text!r}: a rate must be above 0 a second")
    return v


def _duration(text: str) -> float:
    """A duration [s]: a finite number above 0."""
    v = _seconds(text)
    if v <= 0:
        raise argparse.ArgumentTypeError(f"{text!r}: a duration must be above 0 s")
    return v


def _out_file(text: str) -> str:
    """A file to write (checked before the work, not after it): not a folder, in a folder that exists, where a
    file can be created (not /proc)."""
    p = Path(text)
    if p.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is a folder; give a file path")
    if not p.parent.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r}: its folder {str(p.parent)!r} does not exist")
    return _creatable(text)


def _record_target(text: str) -> str:
    """run --record: a path ending in .rrd (the file) or a folder (for a file named by the run), where the
    recording can be created, checked before the run (rerun's writer would fail at its first write)."""
    return _creatable(text, folder=not text.endswith(".rrd"))


def _creatable(text: str, folder: bool = False) -> str:
    from .record.writer import check_output

    try:
        check_output(text, folder=folder)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None
    return text


def _dask(text: str) -> str:
    """A Dask scheduler's address (tcp://host:port) that answers now (not after a 30 s connect timeout)."""
    import socket
    from urllib.parse import urlsplit

    try:
        parts = urlsplit(text if "://" in text else f"tcp://{text}")
        host, port = parts.hostname, parts.port or 8786
    except ValueError:
        host = None
    if not host:
        raise argparse.ArgumentTypeError(f"{text!r} is not a scheduler address; allowed: tcp://host:port")
    try:
        socket.create_connection((host, port), timeout=3).close()
    except OSError as err:
        raise argparse.ArgumentTypeError(f"no Dask scheduler answers at {text!r} ({err.strerror or err})") from None
    return text


def _add_version(parser: argparse.ArgumentParser) -> None:
    """opspace-lab --version: the installed package's version (its metadata), before any command is required."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        number = version("opspace-lab")
    except PackageNotFoundError:
        number = "unknown (not installed: pip install -e .)"
    parser.add_argument("--version", action="version", version=f"opspace-lab {number}")


def _serve_has_no_controller(text: str) -> str:
    """serve --controller: refused, naming the option serve takes (argparse would take it as --controllers)."""
    raise argparse.ArgumentTypeError(f"serve takes --controllers (one arm per controller: --controllers {text}, or "
                                     "--controllers all for eight), not --controller")


def build_parser() -> argparse.ArgumentParser:
    from .control.tasks import TASKS
    from .identify.excitation import DEFAULT_DURATION
    from .plant.presets import PRESETS
    from .record.writer import MAX_RECORDING_GB

    parser = _Parser(
        prog="opspace-lab",
        description="Operational space control lab (Nakanishi et al., IJRR 2008) on the simulated Sarcos Master Arm.",
    )
    _add_version(parser)
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run one benchmark task under one controller and print its errors")
    run.add_argument("--task", default=None, choices=list(TASKS),
                     help="benchmark task (Section 6.1; default figure8_slow, or the recording's with --from)")
    run.add_argument("--controller", default=None,
                     help=f"controller, by number or name (default 5, or the recording's): {_controllers_help()}")
    run.add_argument("--law", default=None, metavar="FILE.py:CLASS",
                     help="your own controller in place of --controller (docs/own-controller.md)")
    _add_deadline(run)
    run.add_argument("--preset", default=None, choices=list(PRESETS),
                     help="plant/model preset (default ideal, or the recording's with --from / --replay-push)")
    run.add_argument("--from", dest="fork", default=None, metavar="REC.rrd@T",
                     help="fork: start from the recorded state at sim time T of REC (joints, velocities, the "
                          "task's phase) under any controller, to the recording's end unless --duration, with the "
                          "pushes REC received after T; under REC's own controller with REC's gains at its start")
    run.add_argument("--replay-push", default=None, metavar="REC.rrd",
                     help="apply the pushes and drags recorded in REC (link, point, force over sim time) to a "
                          "run from REC's first state, so that one push is repeated under each controller")
    run.add_argument("--gains", default=None, choices=("high", "low"), help="gain setting (default: the task's)")
    run.add_argument("--params", default=None, help="controller model: exact, sl_identified or a parameter file")
    run.add_argument("--allow-inconsistent", action="store_true",
                     help="take a physically inconsistent parameter file (e.g. an OLS estimate, Appendix B)")
    run.add_argument("--seed", type=int, default=0)
    _add_family_flags(run)
    run.add_argument("--duration", type=_duration, default=None,
                     help="seconds of sim time (default: the task's; beyond it the star repeats, the figure 8 "
                          "goes on cycling and the step holds)")
    _add_knobs(run)
    run.add_argument("--json", action="store_true", help="print the result as JSON")
    run.add_argument("--record", nargs="?", const="recordings", default=None, metavar="DIR", type=_record_target,
                     help="write a rerun recording to DIR (default ./recordings) or to a path ending in .rrd")
    run.set_defaults(func=cmd_run)

    bench = sub.add_parser("bench", help="the 9 tasks x 8 controllers grid: Tables 1 and 2 beside the paper's")
    _add_selection(bench)
    bench.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="seeds (the paper averaged 3 runs)")
    bench.add_argument("--json", type=_out_file, default=None, metavar="PATH",
                       help="write the rows and the paper's tables as JSON")
    bench.add_argument("--plot", type=_out_file, default=None, metavar="PATH",
                       help="write a PNG like the paper's Figs. 3-6")
    bench.add_argument("--record", nargs="?", const="recordings", default=None, metavar="DIR",
                       help="record every run to DIR (default ./recordings)")
    _add_family_flags(bench)
    bench.add_argument("--dask", default=None, metavar="ADDRESS",
                       help="run on an existing Dask cluster (tcp://host:port)")
    bench.add_argument("--perf", action="store_true",
                       help="instead: each controller's closed-loop step cost against a bare mj_step")
    bench.set_defaults(func=cmd_bench)

    push = sub.add_parser("push", help="the compliance push test (Extension 5) for each controller")
    push.add_argument("--controllers", nargs="+", default=None, help="controllers (default: all 8)")
    _add_law(push)
    push.add_argument("--preset", default="ideal", choices=list(PRESETS))
    push.add_argument("--force", type=float, default=None, help="push magnitude [N] (default 10)")
    push.add_argument("--workers", default=None, type=_positive_int, help="processes (default: the cores)")
    push.add_argument("--plot", type=_out_file, default=None, metavar="PATH",
                      help="write the elbow and hand traces as a PNG")
    push.add_argument("--json", type=_out_file, default=None, metavar="PATH", help="write the metrics as JSON")
    _add_knobs(push)
    push.set_defaults(func=cmd_push)

    sw = sub.add_parser("sweep", help="RMS error against one knob or gain, per controller (a robustness map)")
    sw.add_argument("--param", required=True,
                    help="a knob (model_error, payload, control_rate, sensor_noise) or a gain")
    sw.add_argument("--values", type=float, nargs="+", required=True)
    _add_selection(sw, default_tasks=["figure8_slow"])
    sw.add_argument("--seeds", type=int, nargs="+", default=[0])
    sw.add_argument("--dask", type=_dask, default=None, metavar="ADDRESS", help="run on an existing Dask cluster (tcp://host:port)")
    sw.add_argument("--json", type=_out_file, default=None, metavar="PATH")
    sw.add_argument("--plot", type=_out_file, default=None, metavar="PATH")
    sw.set_defaults(func=cmd_sweep)

    eff = sub.add_parser("effects", help="what separates the controllers: one plant or model effect at a time, "
                                         "all controllers, RMS against the effect's level")
    eff.add_argument("--effects", nargs="+", default=None, metavar="EFFECT",
                     help="model_error, torque_bias, coulomb, actuator_lag, sensor_noise, and the diagnostics "
                          "mass_matrix_error, gravity_error (default: all, each at its default levels)")
    eff.add_argument("--levels", type=float, nargs="+", default=None, help="levels, for a single --effects")
    eff.add_argument("--controllers", nargs="+", default=None, help="controllers by number or name (default: all)")
    _add_law(eff)
    eff.add_argument("--tasks", nargs="+", default=["figure8_slow"], choices=list(TASKS))
    eff.add_argument("--preset", default="sarcos", choices=list(PRESETS), help="the base every effect is added to")
    eff.add_argument("--seeds", type=int, nargs="+", default=[0])
    eff.add_argument("--plant", default=None, metavar="NAME", help=PLANT_HELP)
    eff.add_argument("--workers", default=None, type=_positive_int, help="processes (default: the cores)")
    eff.add_argument("--dask", type=_dask, default=None, metavar="ADDRESS", help="run on an existing Dask cluster (tcp://host:port)")
    eff.add_argument("--json", type=_out_file, default=None, metavar="PATH")
    eff.add_argument("--plot", type=_out_file, default=None, metavar="PATH")
    eff.set_defaults(func=cmd_effects)

    abl = sub.add_parser("ablate", help="the family's error removed part by part (plant's g, plant's M, no "
                                        "friction, ideal sensing): every variant's Table 1 agreement, split, "
                                        "speed dependence and Fig. 6 against docs/criteria.md")
    abl.add_argument("--preset", default="robot", choices=list(PRESETS), help="the preset taken apart")
    abl.add_argument("--variants", nargs="+", default=None, metavar="VARIANT",
                     help="family (the preset as it is), plant_g, plant_M, plant_rigid_body, no_friction, "
                          "ideal_sensing (default: all)")
    abl.add_argument("--controllers", nargs="+", default=None, help="controllers by number or name (default: 1-8)")
    abl.add_argument("--tasks", nargs="+", default=None, choices=list(TASKS), help="tasks (default: all)")
    abl.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="seeds (default: each member once)")
    abl.add_argument("--duration", type=_duration, default=None, help="seconds of sim time a run (default: the task's)")
    abl.add_argument("--workers", default=None, type=_positive_int, help="processes (default: the cores)")
    abl.add_argument("--json", type=_out_file, default=None, metavar="PATH", help="write every variant's numbers "
                     "and the rows as JSON")
    abl.set_defaults(func=cmd_ablate)

    fit = sub.add_parser("fit-preset", help="reproduce sarcos_fit: a wrist torque bias fitted to Table 1 on "
                                            "figure8_slow, and its result on the eight held-out tasks")
    fit.add_argument("--levels", type=float, nargs="+", default=None, help="biases to try [N m] (default 0-0.5)")
    fit.add_argument("--controllers", nargs="+", default=None, help="controllers by number or name (default: all)")
    fit.add_argument("--no-held-out", action="store_true", help="only the search")
    fit.add_argument("--workers", default=None, type=_positive_int, help="processes (default: the cores)")
    fit.add_argument("--json", type=_out_file, default=None, metavar="PATH")
    fit.set_defaults(func=cmd_fit_preset)

    srv = sub.add_parser("serve", help="the browser lab: the arm in 3D, GUI controls, drag-to-perturb, recording")
    srv.add_argument("--host", default="127.0.0.1", help="address to bind (0.0.0.0: every interface, with a warning)")
    srv.add_argument("--port", type=_port, default=8080, help="port, 1-65535 (viser takes the next free one if busy)")
    srv.add_argument("--recordings", default="recordings", metavar="DIR",
                     help="where the session's folder of segment .rrd files and index.json goes")
    srv.add_argument("--no-record", action="store_true", help="start with recording off")
    srv.add_argument("--max-recording-gb", type=float, default=MAX_RECORDING_GB, metavar="GB",
                     help="disk budget of the session's recordings; when reached, recording stops with a notice "
                          "and nothing written is deleted (an arm-hour is about 0.17 GB: the default holds a two-hour "
                          "lecture of eight arms)")
    srv.add_argument("--params", nargs="+", default=[], metavar="FILE",
                     help="parameter files (e.g. identify fit's) to offer in the GUI's model menu")
    srv.add_argument("--allow-inconsistent", action="store_true",
                     help="offer physically inconsistent parameter files too (e.g. OLS estimates, Appendix B)")
    token = srv.add_mutually_exclusive_group()
    token.add_argument("--token-file", default=None, metavar="PATH",
                       help="the instructor token is PATH's first line: only a browser that enters it drives the "
                            "lab, every other one watches (default: $OPSPACE_LAB_TOKEN; none: every browser drives)")
    token.add_argument("--token-prompt", action="store_true",
                       help="type the instructor token at a prompt, twice, not shown (needs a terminal on stdin)")
    token.add_argument("--token", default=None,
                       help="the instructor token on the command line: it works, with a warning (the process list "
                            "shows it to every local user); rather $OPSPACE_LAB_TOKEN, --token-file or --token-prompt")
    srv.add_argument("--allow-origin", action="append", default=[], metavar="ORIGIN",
                     help="also accept the websocket from pages of ORIGIN (scheme://host:port); repeatable")
    srv.add_argument("--max-connections-per-address", type=_positive_int, default=None, metavar="N",
                     help="open websockets (pages) one address may hold: the next is refused, never the "
                          "instructor's once it drives (default 8; behind a proxy or NAT, the class's size)")
    srv.add_argument("--max-messages-per-address", type=_rate, default=None, metavar="RATE",
                     help="messages a second of all of one address's pages together, after a burst of twice as "
                          "many (default 200; a dragging page sends about 20)")
    srv.add_argument("--controllers", nargs="+", default=None, metavar="C",
                     help="side by side: one arm per controller (numbers 1-8 or names, each once; all: eight), the "
                          "same task on one clock (default: one arm)")
    srv.add_argument("--controller", type=_serve_has_no_controller, default=None, help=argparse.SUPPRESS)
    _add_law(srv, "an arm of its own beside --controllers' (alone: one arm of it)")
    srv.add_argument("--lesson", default=None, metavar="NAME", type=_lesson_name,
                     help="open at a lesson's first step (opspace-lab lesson list); the panel's Lesson folder "
                          "steps through it (Back, Again, Next) and offers every lesson")
    srv.set_defaults(func=cmd_serve)

    exp = sub.add_parser("export-scene", help="record a run's 3D scene as NAME.viser and a self-contained NAME.html")
    exp.add_argument("--task", default="figure8_slow", choices=list(TASKS) + ["hold"])
    exp.add_argument("--controller", default="5", help=f"controller, by number or name: {_controllers_help()}")
    exp.add_argument("--preset", default="ideal", choices=list(PRESETS))
    exp.add_argument("--duration", type=_duration, default=None, help="seconds of sim time (default: the task's)")
    exp.add_argument("--push-at", type=_seconds, default=None, help="apply the scripted elbow push at this time [s]")
    exp.add_argument("--controllers", nargs="+", default=None, metavar="C",
                     help="side by side: one arm per controller (numbers or names, each once; all: eight), in place "
                          "of --controller")
    exp.add_argument("--lesson", default=None, metavar="NAME",
                     help="a lesson's steps one after another (opspace-lab lesson list, or all): -o is then the "
                          "folder (default static_scenes) for lesson_NAME.html and the lessons' index lessons.html")
    exp.add_argument("-o", "--output", default=None,
                     help="path without extension, e.g. static_scenes/figure8_c5 (required but with --lesson)")
    exp.set_defaults(func=cmd_export)

    ident = sub.add_parser("identify", help="physically consistent parameter identification (Appendix B)")
    isub = ident.add_subparsers(dest="step", required=True)
    col = isub.add_parser("collect", help="drive a preset's plant with exciting motion and log the readings")
    col.add_argument("--preset", default="sarcos", choices=list(PRESETS), help="plant (and its sensing) to excite")
    col.add_argument("--duration", type=_duration, default=DEFAULT_DURATION,
                     help="robot time [s] (the paper used 40 min = 2400)")
    col.add_argument("--seed", type=int, default=0, help="the trajectory's and the noise's draw")
    col.add_argument("--sensor-noise", type=float, default=None, help="joint angle noise std [rad] (the preset's)")
    col.add_argument("--payload", type=float, default=None, help="mass at the hand, plant only [kg]")
    col.add_argument("-o", "--output", type=_out_file, default="excitation.npz", metavar="PATH",
                     help="where the data go (.npz)")
    col.set_defaults(func=cmd_identify_collect)
    fit = isub.add_parser("fit", help="OLS, the consistent NLS and the convex projection, as parameter files")
    fit.add_argument("data", help="the .npz of `identify collect`")
    fit.add_argument("-o", "--output", default="identified", metavar="DIR",
                     help="folder for ols.txt, consistent.txt, projected.txt and fit.json")
    fit.add_argument("--cutoff", default="auto", help="zero-phase low-pass [Hz] on q and tau before the "
                     "differences, or none (default auto: none for noise-free data, else 10)")
    fit.add_argument("--holdout", type=float, default=0.25, help="fraction of the data (at its end) held out")
    fit.set_defaults(func=cmd_identify_fit)
    rep = isub.add_parser("report", help="held-out torques, parameter error, min eig M(q), validity, bench subset")
    rep.add_argument("fit", metavar="DIR", help="the folder `identify fit` wrote")
    rep.add_argument("--tasks", nargs="+", default=["figure8_slow", "step"], choices=list(TASKS))
    rep.add_argument("--controllers", nargs="+", default=None, help="controllers by number or name (default: all)")
    rep.add_argument("--postures", type=int, default=2000, help="random postures for the min eigenvalue of M(q)")
    rep.add_argument("--workers", default=None, type=_positive_int, help="processes (default: the cores)")
    rep.add_argument("--json", type=_out_file, default=None, metavar="PATH", help="also write the numbers as JSON")
    rep.set_defaults(func=cmd_identify_report)

    chk = sub.add_parser("check-law", help="grade your own controller: the paper's properties, each PASS or FAIL with "
                                           "its number (docs/own-controller.md)")
    chk.add_argument("law", metavar="FILE.py:CLASS", help="the file and the class of your law")
    chk.add_argument("--json", type=_out_file, default=None, metavar="PATH", help="also write the card as JSON")
    chk.set_defaults(func=cmd_check_law)

    comp = sub.add_parser("compile", help="build the compiled closed-loop step into numba's cache now (once per "
                                          "installation, 2-3 minutes; until then commands run the reference step)")
    comp.set_defaults(func=cmd_compile)

    ref = sub.add_parser("reference", help="print this command line's reference (docs/cli.md)")
    ref.set_defaults(func=cmd_reference)

    _add_recording_commands(sub)
    _add_lesson_commands(sub)
    return parser


def _lesson_name(value: str) -> str:
    from .lessons import get_lesson

    try:
        return get_lesson(value).name
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def _add_lesson_commands(sub) -> None:
    """lesson list | run NAME | guide: the paper taught in steps, each claim measured (docs/lessons.md)."""
    les = sub.add_parser("lesson", help="the paper taught in steps: list the lessons, run one headless with every "
                                        "claim measured, or write the lecturer's guide")
    lsub = les.add_subparsers(dest="lesson_command", required=True)
    ll = lsub.add_parser("list", help="the lessons, one a line")
    ll.add_argument("--json", action="store_true", help="every lesson with its steps, each step's question, its "
                                                        "choices (as the Predict buttons letter them) and the "
                                                        "rule by which its run decides the answer, as JSON")
    ll.set_defaults(func=cmd_lesson_list)
    lr = lsub.add_parser("run", help="every step in sim time: each claim with its number, PASS or FAIL, and the "
                                     "answer its run decides (exit 0 only when all claims hold)")
    lr.add_argument("name", help="a lesson (opspace-lab lesson list), or all")
    lr.set_defaults(func=cmd_lesson_run)
    lg = lsub.add_parser("guide", help="the lecturer's guide from the definitions, with the numbers of a run")
    lg.add_argument("-o", "--output", type=_out_file, default=None, help="write it here (default: print it)")
    lg.set_defaults(func=cmd_lesson_guide)


RECORDING_COMMANDS = ("inspect", "compare")


def _add_recording_commands(sub) -> None:
    """inspect and compare: they read recordings only, and parse without the lab's models (see main)."""
    ins = sub.add_parser("inspect", help="print a recorded run's settings and summary metrics")
    ins.add_argument("recording", help="a .rrd file written by the lab, or a live session's folder (its index)")
    ins.set_defaults(func=cmd_inspect)

    cmp = sub.add_parser("compare", help="tabulate recorded runs of one task and merge them into one recording")
    cmp.add_argument("recordings", nargs="+",
                     help=".rrd files written by the lab, or session folders (all their segments of one task)")
    cmp.add_argument("--task", default=None, help="the task to take from session folders that hold several")
    cmp.add_argument("-o", "--output", default=None,
                     help="write the merged recording here (.rrd; never one of the inputs); open it with rerun")
    cmp.set_defaults(func=cmd_compare)


PLANT_HELP = ("a family preset's plant member, a set of params/ (e.g. sl_oct2011_constrained): pinned instead of "
              "drawn by the seed (the unknown physics is still the seed's)")


def _add_family_flags(p) -> None:
    p.add_argument("--plant", default=None, metavar="NAME", help=PLANT_HELP)
    p.add_argument("--c1-anchored", action="store_true",
                   help="controller 1 with SL's anchored reference (eq. (13) restarted at the measured q every tick, "
                        "as in SL's 2019 impedance_test_task.c port): run (and in bench's tables its own column 1a)")


def _is_controller_1(key) -> bool:
    from .control.catalog import controller_info

    try:
        return controller_info(key).number == 1
    except ValueError:  # not one of the eight (an own law)
        return False


def _preset(name: str, args, anchored: bool = False) -> str | Preset:
    """The preset of the command: by name, with --plant's member pinned (plant.family.pin) and controller 1
    anchored if asked (a Preset then, not a name)."""
    from .plant.family import pin
    from .plant.presets import get_preset

    pre: str | Preset = name
    if getattr(args, "plant", None):
        pre = pin(get_preset(name), args.plant)
    if anchored:
        from .studies.family import anchored as anchor

        pre = anchor(pre)
    return pre


def _add_knobs(p, knobs: type[Knobs] | None = None) -> None:
    """One flag per plant knob, generated from its field (plant.knobs.Knobs, or a class derived from it):
    --<name with dashes>, a float (or several, with the field's nargs), the field's help."""
    from .plant.knobs import Knobs, knob_fields

    for f in knob_fields(knobs or Knobs):
        extra = {k: f.metadata[k] for k in ("nargs", "metavar") if k in f.metadata}
        p.add_argument(f"--{f.name.replace('_', '-')}", type=float, default=None, help=f.metadata["help"], **extra)


def _knobs(args, knobs: type[Knobs] | None = None) -> dict:
    """The knobs given on the command line, name -> value (Knobs.set()); one value of a many-valued knob (the
    torque bias) stands for every joint."""
    from .plant.knobs import Knobs, knob_fields

    given = {}
    for f in knob_fields(knobs or Knobs):
        v = getattr(args, f.name, None)
        if v is not None and "nargs" in f.metadata and len(v) == 1:
            v = v[0]
        given[f.name] = v
    return (knobs or Knobs).from_dict(given).set()


def _add_selection(p, default_tasks=None) -> None:
    from .control.tasks import TASKS
    from .plant.presets import PRESETS

    p.add_argument("--controllers", nargs="+", default=None, help="controllers by number or name (default: all)")
    p.add_argument("--tasks", nargs="+", default=default_tasks, choices=list(TASKS), help="tasks (default: all)")
    p.add_argument("--preset", default="ideal", choices=list(PRESETS))
    p.add_argument("--workers", default=None, type=_positive_int, help="processes (default: the cores)")
    _add_law(p)
    _add_knobs(p)


def _add_law(p, what: str = "a column of its own beside the controllers") -> None:
    p.add_argument("--law", action="append", default=[], metavar="FILE.py:CLASS",
                   help=f"your own controller (docs/own-controller.md): {what}; repeatable")
    _add_deadline(p)


def _add_deadline(p) -> None:
    p.add_argument("--law-deadline", type=float, default=None, metavar="MS",
                   help="how long a law's guest process may take to answer one control step [ms] (default 250); a "
                        "law that misses it is replaced (live) or stops its run")


def _law_limits(args) -> None:
    """--law-deadline [ms] for every guest this command starts (control.guest.set_limits)."""
    ms = getattr(args, "law_deadline", None)
    if ms is not None:
        from .control.guest import set_limits

        if not (math.isfinite(ms) and 0.01 <= ms <= 10000):
            raise ValueError(f"--law-deadline {ms:g}: allowed 0.01 to 10000 ms")
        set_limits(deadline=ms / 1000.0)


def _laws(args) -> list:
    """The --law laws (control.external.LawSpec), each file loaded in a guest, its class checked and called once
    there (_law)."""
    _law_limits(args)
    return [_law(text) for text in getattr(args, "law", None) or []]


def _law(text: str):
    """`FILE.py:Class` loaded in a guest and called once at the start state (control.law_state.first_call): a law
    that does not load, or hangs, exits or raises at its first call, is one line here (exit 2)."""
    from .control.external import parse_law
    from .control.law_state import first_call
    from .model.dynamics import controller_model
    from .model.robot import load_robot

    spec = parse_law(text)
    first_call(spec, controller_model(load_robot()))
    return spec


def _controllers(args) -> list:
    """--controllers' numbers (default: all eight), then the --law laws."""
    from .control.catalog import controller_info

    return [controller_info(c).number for c in (args.controllers or CONTROLLERS)] + _laws(args)


def _compiled_first() -> None:
    """The grids gain from the compiled step: built here first where numba's cache lacks it (its progress on
    stderr), unless OPSPACE_LAB_STEP=reference."""
    from .run.step import prepare, step_choice

    prepare("reference" if step_choice() == "reference" else "compiled")


def cmd_compile(args) -> int:
    from .run.step import describe_first_use, prepare

    prepare("compiled")
    print(f"opspace-lab: {describe_first_use()}")
    return 0


def cmd_bench(args) -> int:
    from .control.tasks import TASKS
    from .plant.presets import get_preset
    from .run.parallel import run_all
    from .studies.bench import FIGURE_TASKS, bench_json, plot, report
    from .studies.family import add_steady_offsets, family_report
    from .studies.family import specs as family_specs

    if args.perf:
        from .studies.costs import guest_costs, step_costs, step_stages

        laws = _laws(args)
        _compiled_first()
        rows = step_costs(args.preset, laws=laws)
        print(f"closed-loop step (Runner.step: sensing, target, model, law, delay, actuator, mj_step, log row), "
              f"preset {args.preset}, figure8_slow, medians of 15 x 1000 steps, interleaved with the bare mj_step")
        print("| controller | step [us] | ratio to bare mj_step |\n|---|---|---|")
        for r in rows:
            who = r["name"] if str(r["controller"]).startswith("law:") else f"{r['controller'] or '-'} {r['name']}"
            print(f"| {who} | {r['step_us']:.1f} | {r['ratio']:.2f} |")
        print(f"\nwhere a control step of controller 5 goes (preset {args.preset}, each stage timed alone):")
        print("| stage | us |\n|---|---|")
        for name, us in step_stages(5, preset=args.preset):
            print(f"| {name} | {us:.2f} |")
        print("\nan own law's guest boundary per control step (control.guest: shared block, two pipe wake-ups), at "
              "the start state, medians of 3000 calls; Trivial returns s.h, so its round trip is the boundary:")
        print("| law | round trip [us] | 99th percentile [us] | in the guest [us] |\n|---|---|---|---|")
        for r in guest_costs(laws):
            print(f"| {r['law']} | {r['round_trip_us']:.1f} | {r['p99_us']:.1f} | {r['guest_us']:.1f} |")
        return 0
    controllers = _controllers(args)
    tasks = args.tasks or list(TASKS)
    preset = _preset(args.preset, args)
    name = get_preset(preset).name
    specs = family_specs(preset, controllers, tasks, args.seeds, _knobs(args), args.c1_anchored, args.record,
                         trajectory_tasks=FIGURE_TASKS if args.plot else ())
    _compiled_first()
    rows = add_steady_offsets(run_all(specs, workers=args.workers, dask=args.dask), keep_trajectories=bool(args.plot))
    controllers = [getattr(c, "tag", c) for c in controllers]  # an own law's column: "law:ClassName"
    print(report([r for r in rows if not r.get("c1_anchored")], controllers, name))
    text, evidence = family_report(rows, preset)
    print("\n" + text)
    if args.json:
        settings = {"controllers": controllers, "tasks": tasks, "seeds": args.seeds, "knobs": _knobs(args),
                    "plant": args.plant, "c1_anchored": args.c1_anchored}
        Path(args.json).write_text(json.dumps(bench_json(rows, name, settings) | {"evidence": evidence}, indent=1))
    if args.plot:
        plot(rows, args.plot, name)
        print(f"figure: {args.plot}")
    return 0


def cmd_push(args) -> int:
    from .studies.push import push_plot, push_table, push_test

    rows = push_test(_controllers(args), args.preset, args.force, workers=args.workers, knobs=_knobs(args))
    print(push_table(rows))
    if args.json:
        Path(args.json).write_text(json.dumps([{k: v for k, v in r.items() if k != "trace"} for r in rows], indent=1))
    if args.plot:
        push_plot(rows, args.plot)
        print(f"figure: {args.plot}")
    return 0


def cmd_sweep(args) -> int:
    from .studies.sweep import sweep, sweep_plot

    if _knobs(args):
        raise ValueError("sweep varies one parameter: give the others through --preset, not as knobs")
    _compiled_first()
    rows = sweep(args.param, args.values, _controllers(args), args.tasks, args.seeds, args.preset, args.workers,
                 args.dask)
    print(f"| task | controller | {args.param} | RMS position [m] | diverged |\n|---|---|---|---|---|")
    for r in rows:
        rms = "-" if r["rms_position_m"] is None else f"{r['rms_position_m']:.5f}"
        print(f"| {r['task']} | {r['controller']} | {r['value']:g} | {rms} | {r['diverged']} |")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    if args.plot:
        sweep_plot(rows, args.plot)
        print(f"figure: {args.plot}")
    return 0


def cmd_effects(args) -> int:
    from .studies.effects import EFFECTS, effects, effects_plot, effects_table

    names = args.effects or list(EFFECTS)
    unknown = [e for e in names if e not in EFFECTS]
    if unknown:
        raise ValueError(f"unknown effect(s) {', '.join(unknown)}; allowed: {', '.join(EFFECTS)}")
    if args.levels is not None and len(names) != 1:
        raise ValueError("--levels goes with a single --effects")
    chosen = {e: tuple(args.levels) if args.levels is not None else EFFECTS[e] for e in names}
    _compiled_first()
    result = effects(chosen, _controllers(args), args.tasks, args.seeds, _preset(args.preset, args), args.workers,
                     args.dask)
    print(effects_table(result))
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1))
    if args.plot:
        effects_plot(result, args.plot)
        print(f"figure: {args.plot}")
    return 0


def cmd_ablate(args) -> int:
    from .control.catalog import controller_info
    from .studies.ablate import ablate, markdown, summary

    controllers = [controller_info(c).number for c in args.controllers or range(1, 9)]
    _compiled_first()
    rows = ablate(args.preset, args.variants, controllers, args.tasks, args.seeds, args.duration, args.workers)
    summ = summary(rows)
    print(markdown(summ))
    if args.json:
        settings = {k: getattr(args, k) for k in ("preset", "variants", "tasks", "seeds", "duration")}
        Path(args.json).write_text(json.dumps({"settings": settings | {"controllers": controllers},
                                               "variants": summ, "rows": rows}, indent=1))
    return 0


def cmd_fit_preset(args) -> int:
    from .studies.fit_preset import LEVELS, fit_report, held_out, search

    controllers = _controllers(args)
    _compiled_first()
    found = search(tuple(args.levels) if args.levels else LEVELS, controllers, args.workers)
    held = None if args.no_held_out else held_out(controllers, args.workers)
    print(fit_report(found, held))
    if args.json:
        Path(args.json).write_text(json.dumps({"search": found, "held_out": held}, indent=1))
    return 0


def _check_param_file(params: str) -> None:
    """A parameter FILE given on the command line must be physically consistent (the named sets of robots/ are
    what they are: SL's raw identification is the sarcos preset's model on purpose)."""
    from .model.dynamics import param_sets
    from .model.params import load_params, physical_problems
    from .model.robot import load_robot

    robot = load_robot()
    if params in param_sets(robot):
        return
    problems = physical_problems(load_params(params, robot.joint_names))
    if problems:
        raise ValueError(f"parameter file {params!r} is physically inconsistent: {'; '.join(problems[:3])}"
                         + (f" (and {len(problems) - 3} more)" if len(problems) > 3 else "")
                         + "; pass --allow-inconsistent to run with it anyway")


def cmd_run(args) -> int:
    from .control.external import controller_key, gains_for, is_law, tag_of
    from .control.gains import Gains
    from .control.tasks import get_task
    from .plant.presets import KNOBS
    from .run.experiment import fork_start, push_replay, run_experiment

    if args.fork and args.replay_push:
        raise ValueError("--from and --replay-push start a run in two different ways: give one")
    start: dict | None = None
    replay: PushReplay | None = None
    origin: dict | None = None
    if args.fork:
        start, origin, replay = fork_start(args.fork, args.task)
    elif args.replay_push:
        replay, start, origin = push_replay(args.replay_push)
    task = args.task or (origin["task"] if origin else "figure8_slow")
    if args.replay_push and origin is not None and task != origin["task"]:
        raise ValueError(f"--replay-push replays {origin['task']}'s pushes on the same task, not {task}")
    preset = args.preset or (origin["preset"] if origin else "ideal")
    if args.law and args.controller:
        raise ValueError("--law runs your own controller in place of --controller: give one of them")
    _law_limits(args)
    controller = _law(args.law) if args.law else (args.controller or (origin["controller"] if origin else 5))
    if is_law(controller) and not args.law:
        raise ValueError(f"the recording ran your own law {controller}: give it with "
                         f"--law FILE.py:{str(controller)[4:]}")
    controller = controller_key(controller)
    knobs = _knobs(args) or {k: v for k, v in (origin or {}).get("knobs", {}).items() if k in KNOBS}
    gains = None
    if args.gains is not None:
        gains = gains_for(controller, args.gains)
    elif origin and tag_of(controller) == origin["controller"] and origin.get("gains"):
        gains = Gains(**origin["gains"])  # the same controller goes on with the gains it was recorded with
    if args.params is not None and not args.allow_inconsistent:
        _check_param_file(args.params)
    if args.c1_anchored and not _is_controller_1(controller):
        raise ValueError(f"--c1-anchored is a variant of controller 1, not of controller {controller}")
    if args.plant or args.c1_anchored:
        preset = _preset(preset, args, anchored=args.c1_anchored)
    res = run_experiment(task, controller=controller, preset=preset, seed=args.seed, gains=gains,
                         params=args.params, record=args.record or False, duration=args.duration, start=start,
                         replay=replay, knobs=knobs)
    if args.json:
        from .run.step import first_use

        print(json.dumps(res.summary() | {"preset": res.settings["preset"], "settings": res.settings,
                                          "step": (first_use or {}).get("step")}, indent=2))
        return _run_status(res)
    print(f"task        {res.task} ({get_task(res.task).label})")
    print(f"controller  {res.controller}: {res.settings['controller_label']}")
    print(f"preset      {res.settings['preset']} (controller model: {res.settings['params']})")
    if res.settings.get("forked_from"):
        print(f"forked from {res.settings['forked_from']} (its state and task phase)")
    if res.settings.get("replayed_from"):
        print(f"pushes of   {res.settings['replayed_from']} applied again")
    if res.diverged:
        print(f"DIVERGED    {res.message}")
    else:
        print(f"RMS position error     {res.rms_position:.6f} m")
        if res.rms_orientation is not None:
            print(f"RMS orientation error  {res.rms_orientation:.6f} (norm of eq. (72))")
    print(f"model vs plant  M(q) {100 * res.model_error_M:.2f} %, g(q) {100 * res.model_error_g:.2f} % "
          "(relative, mean over the run)")
    print(f"saturated   {res.saturated} of {res.control_steps} control steps"
          + ("  INVALID: over 5 % at a torque limit (the paper's watchdog)" if res.invalid else ""))
    if res.recording:
        print(f"recording   {res.recording}")
    return _run_status(res)


def _run_status(res) -> int:
    """A run that diverged or whose law failed: exit 1, its message on stderr too."""
    if res.diverged:
        print(f"opspace-lab: run diverged: {res.message}", file=sys.stderr)
        return 1
    return 0


TOKEN_VARIABLE = "OPSPACE_LAB_TOKEN"
TOKEN_ON_COMMAND_LINE = ("opspace-lab: warning: --token puts the instructor token on the command line, where the "
                         "process list (ps) shows it to every local user of this machine; give it in "
                         f"${TOKEN_VARIABLE}, in a file (--token-file PATH) or at a prompt (--token-prompt) instead")


def serve_token(args, environ=None) -> str | None:
    """serve's instructor token from one place: --token-file PATH (its first line), --token-prompt (typed, not
    shown), --token T (with a warning: the process list shows T), else $OPSPACE_LAB_TOKEN; None: no instructor
    mode. Checked as serve checks it (preflight.check_token) before any warning, so that a refusal is one line;
    the token itself is never printed."""
    from .server.preflight import check_token, token_from_file, token_from_prompt

    environ = os.environ if environ is None else environ
    token: str | None
    warning: str | None
    if args.token_file is not None:
        token, warning = token_from_file(args.token_file)
        check_token(token, f"the token of --token-file {args.token_file!r}")
    elif args.token_prompt:
        token, warning = check_token(token_from_prompt(), "the token typed at --token-prompt"), None
    elif args.token is not None:
        token, warning = check_token(args.token, "--token"), TOKEN_ON_COMMAND_LINE
    else:
        token, warning = check_token(environ.get(TOKEN_VARIABLE), f"${TOKEN_VARIABLE}"), None
    if warning:
        print(warning, file=sys.stderr, flush=True)
    return token


def cmd_serve(args) -> int:
    from .server import serve

    token = serve_token(args)
    laws = _laws(args)
    if laws and args.controllers == ["all"]:
        raise ValueError("--controllers all fills the lab's eight arms: name at most seven beside --law")
    controllers = [*(args.controllers or []), *laws] or None  # a law's arm after the built-ins'
    if args.lesson and controllers:
        raise ValueError("--lesson sets the arms of each step itself: leave out --controllers and --law")
    from .lessons import LESSONS
    from .lessons.live import syllabus
    from .server.addresses import Budgets

    rate = args.max_messages_per_address or Budgets.rate
    budgets = Budgets(connections=args.max_connections_per_address or Budgets.connections, rate=rate,
                      burst=max(1, round(2 * rate)))
    serve(args.host, args.port, None if args.no_record else args.recordings, models=args.params, token=token,
          allow_origins=args.allow_origin, allow_inconsistent=args.allow_inconsistent,
          max_recording_gb=args.max_recording_gb, controllers=controllers, syllabus=syllabus(LESSONS, measure=True),
          lesson=args.lesson, budgets=budgets)
    return 0


def cmd_check_law(args) -> int:
    """The card printed; exit status 1 where a graded check failed."""
    from dataclasses import asdict

    from .control.external import parse_law
    from .studies.law_card import card, card_text

    _law_limits(args)
    spec = parse_law(args.law)
    checks = card(spec)
    print(card_text(spec, checks))
    if args.json:
        Path(args.json).write_text(json.dumps({"law": str(spec), "checks": [asdict(c) for c in checks]}, indent=1))
    return 1 if any(c.passed is False for c in checks) else 0


def cmd_export(args) -> int:
    from .server.export import export_scene

    if args.lesson is not None:
        return _export_lessons(args)
    if args.output is None:
        raise ValueError("export-scene needs -o PATH (a path without extension, e.g. static_scenes/figure8_c5)")
    viser_path, html_path = export_scene(args.task, args.controller, args.output, args.preset, args.duration,
                                         args.push_at, controllers=args.controllers)
    for p in (viser_path, html_path):
        print(f"{p}  ({p.stat().st_size / 1e6:.1f} MB)")
    return 0


def _export_lessons(args) -> int:
    from .lessons import LESSONS, get_lesson
    from .lessons.export import export_lesson

    for lesson in LESSONS if args.lesson == "all" else (get_lesson(args.lesson),):
        for p in export_lesson(lesson, args.output or "static_scenes"):
            print(f"{p}  ({p.stat().st_size / 1e6:.1f} MB)")
    print(f"{Path(args.output or 'static_scenes') / 'lessons.html'}  (the lessons' index)")
    return 0


def cmd_identify_collect(args) -> int:
    from .identify.excitation import collect, save_log

    knobs = {k: getattr(args, k) for k in ("sensor_noise", "payload") if getattr(args, k) is not None}
    log = collect(args.preset, args.duration, args.seed, **knobs)
    path = save_log(args.output, log)
    m = log.meta
    print(f"{path}: {m['duration']:g} s on preset {m['preset']} at {m['physics_rate']:g} Hz "
          f"({m['limit_contacts']} samples at a joint limit, {m['torque_saturated']} torque-saturated)")
    return 0


def cmd_identify_fit(args) -> int:
    from .identify.fit import fit

    cutoff = args.cutoff
    if cutoff not in ("auto", "none"):
        try:
            cutoff = float(cutoff)
        except ValueError:
            raise ValueError(f"--cutoff must be a frequency [Hz], auto or none, got {args.cutoff!r}") from None
    s = fit(args.data, args.output, None if cutoff == "none" else cutoff, args.holdout)
    print(f"regression: {s['samples']} samples, rank {s['rank']} of {s['parameters']} parameters; "
          f"{len(s['unidentifiable'])} not identifiable at all ({', '.join(s['unidentifiable'])}), "
          f"{len(s['identifiable_alone'])} identifiable on their own")
    for name, path in s["files"].items():
        extra = f", {s['iterations'][name]} iterations" if name in s["iterations"] else ""
        print(f"{name:10s} torque RMS {s['fit_rms'][name]:.3g} N m{extra}  -> {path}")
    return 0


def cmd_identify_report(args) -> int:
    from .identify.report import report, report_markdown

    _compiled_first()
    rep = report(args.fit, args.tasks, _controllers(args), args.postures, args.workers, progress=True)
    print(report_markdown(rep))
    if args.json:
        Path(args.json).write_text(json.dumps(rep, indent=2))
    return 0


def cmd_lesson_list(args) -> int:
    from .lessons import LESSONS
    from .lessons.guide import lessons_json

    if getattr(args, "json", False):
        print(json.dumps(lessons_json(LESSONS), indent=1, ensure_ascii=False))
        return 0
    for lesson in LESSONS:
        print(f"{lesson.name:24s} {lesson.title} ({len(lesson.steps)} step{'s' if len(lesson.steps) > 1 else ''}; "
              f"{lesson.section})")
    return 0


def cmd_lesson_run(args) -> int:
    from .lessons import LESSONS, get_lesson
    from .lessons.runner import run_lesson

    lessons = LESSONS if args.name == "all" else (get_lesson(args.name),)
    results = [c for lesson in lessons for step in run_lesson(lesson) for c in step]
    failed = [c for c in results if not c.holds]
    print(f"{len(results) - len(failed)} of {len(results)} claims hold")
    return 0 if not failed else 1


def cmd_lesson_guide(args) -> int:
    from .lessons import LESSONS
    from .lessons.guide import guide_markdown
    from .lessons.runner import run_lesson

    measured = {lesson.name: run_lesson(lesson, out=lambda _: None) for lesson in LESSONS}
    text = guide_markdown(LESSONS, measured)
    if args.output:
        Path(args.output).write_text(text)
        print(f"wrote {args.output}")
    else:
        print(text, end="")
    return 0


def reference_markdown() -> str:
    """Every subcommand's help, as docs/cli.md's reference (fixed width, so it is reproducible)."""
    import os

    old = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = "100"
    try:
        parser = build_parser()
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        parts = ["```text", parser.format_help().rstrip(), "```"]
        todo = [(f"opspace-lab {name}", p) for name, p in sub.choices.items()]
        while todo:
            prog, p = todo.pop(0)
            parts += ["", f"### `{prog}`", "", "```text", p.format_help().rstrip(), "```"]
            nested = [a for a in p._actions if isinstance(a, argparse._SubParsersAction)]
            todo[:0] = [(f"{prog} {n}", q) for a in nested for n, q in a.choices.items()]
        return "\n".join(parts)
    finally:
        if old is None:
            del os.environ["COLUMNS"]
        else:
            os.environ["COLUMNS"] = old


def cmd_reference(args) -> int:
    print(reference_markdown())
    return 0


def cmd_inspect(args) -> int:
    from .record.reader import inspect_text, read_recording

    if Path(args.recording).is_dir():
        from .record.reader import session_text

        print(session_text(args.recording))
    else:
        print(inspect_text(read_recording(args.recording, norms_only=True)))
    return 0


def cmd_compare(args) -> int:
    from .record.compare import compare

    table, out = compare(args.recordings, args.output, args.task)
    print(table)
    if out:
        print(f"merged recording: {out}")
    return 0


_pending_signal = [0]


def _inside_numba(frame) -> bool:
    while frame is not None:
        if frame.f_globals.get("__name__", "").startswith("numba."):
            return True
        frame = frame.f_back
    return False


def _terminate(signum, frame):
    """SIGTERM (SystemExit) and Ctrl-C (KeyboardInterrupt) end the command so that open recordings are
    finalised. Never inside numba's own Python callbacks (a compiled kernel boxing the array it returns): an
    exception raised there surfaces as numba's SystemError, so the signal is handled again 2 ms later."""
    if _inside_numba(frame):
        _pending_signal[0] = signum
        signal.setitimer(signal.ITIMER_REAL, 0.002)
        return
    if signum == signal.SIGINT:
        raise KeyboardInterrupt
    raise SystemExit(128 + signum)


def _retry(_alarm, frame):
    if _pending_signal[0]:
        _terminate(_pending_signal[0], frame)


# The commands that run short work on the step: where numba's cache lacks the compiled step, the reference step
# at once (the grids build it first: _compiled_first; serve runs the reference step while it builds).
_STEPPED = {cmd_run, cmd_push, cmd_check_law, cmd_export, cmd_identify_collect, cmd_lesson_run, cmd_lesson_guide}


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser: argparse.ArgumentParser
    if argv and argv[0] in RECORDING_COMMANDS:  # a light parser: reading a recording needs no pinocchio or MuJoCo
        parser = _Parser(prog="opspace-lab")
        _add_version(parser)
        _add_recording_commands(parser.add_subparsers(dest="command", required=True))
    else:
        parser = build_parser()
    args = parser.parse_args(argv)
    signal.signal(signal.SIGTERM, _terminate)
    signal.signal(signal.SIGALRM, _retry)
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        signal.signal(signal.SIGINT, _terminate)
    try:
        if args.func in _STEPPED:  # the step chosen before the command calls any compiled function (run.step)
            from .run.step import prepare

            prepare()
        return args.func(args)
    except (ValueError, OSError, OverflowError) as err:  # a bad value or file: one line naming it, no traceback
        print(f"opspace-lab: error: {' '.join(str(err).split())}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
