"""`python -m opspace_lab.perf [recording|live|load|soak|recordings|readers|class|runs|guests|flood|churn]`: the
benchmarks of this package's docstring, each printed as one report."""

from __future__ import annotations

from typing import TYPE_CHECKING

from .. import perf
from ..studies.costs import recording_overhead, run_costs
from .live import live_rtf, load
from .memory import many_recordings, soak
from .reading import readers

if TYPE_CHECKING:
    from ..control.external import LawSpec


def main(argv: list[str] | None = None) -> int:
    import argparse

    parser = argparse.ArgumentParser(prog="python -m opspace_lab.perf", description=perf.__doc__.split("\n\n")[0])
    parser.add_argument("what", nargs="?", default="recording",
                        choices=("recording", "live", "load", "soak", "recordings", "readers", "class", "runs",
                                 "guests", "flood", "churn"),
                        help="recording: its cost per step (default); live: the browser lab's real-time factor with "
                             "browsers; load: the same with many websocket clients; soak: a live session's memory, "
                             "threads and disk; recordings: threads over many recorded runs; readers: inspect and "
                             "compare on an hour of session; class: compare of an eight-arm session against reading "
                             "its files once; runs: whole runs against their steps and bare mj_steps (the set-up's "
                             "bill); guests: a live lab beside laws that misbehave (control.guest); "
                             "flood: one laptop's flood against the lab's clock and the instructor's Pause; churn: "
                             "threads and memory after clients come and go")
    parser.add_argument("--minutes", type=float, default=None,
                        help="soak: the session's length (default 10); readers: the file's (default 60); class: "
                             "the session's (default 10)")
    parser.add_argument("--runs", type=int, default=200, help="recordings: recorded runs")
    parser.add_argument("--busy", type=int, default=0, help="flood: busy loops beside the lab")
    parser.add_argument("--silent", type=int, default=700, help="flood: the laptop's silent websockets")
    parser.add_argument("--clients", type=int, default=25, help="load: websocket clients")
    parser.add_argument("--repeats", type=int, default=5, help="recording: interleaved runs of each kind; class: "
                        "interleaved pairs of reading and compare")
    parser.add_argument("--browsers", type=int, nargs="+", default=[1, 3], help="live: browsers per measurement")
    parser.add_argument("--arms", type=int, default=1, help="live: arms side by side (controllers 1..ARMS), 1-8")
    parser.add_argument("--seconds", type=float, default=15.0, help="live: the measured window [s]")
    parser.add_argument("--warmup", type=float, default=10.0, help="live: seconds the pages render before it [s]")
    parser.add_argument("--twins", action="store_true",
                        help="live: each arm also steps an unpushed copy of itself (16 plants for 8 arms)")
    parser.add_argument("--physics", action="store_true", help="live: the page's physics views on (docs/lab.md)")
    parser.add_argument("--law", default=None, metavar="FILE.py:CLASS",
                        help="live: one arm of this own law (docs/own-controller.md) beside one arm of controller 5, "
                             "each measured alone with the same browsers")
    parser.add_argument("--browser-priority", choices=("low", "chromium"), default="low",
                        help="live: the pages at nice 19 (low, default: they take what the lab leaves, as browsers on "
                             "a class's own machines) or as Chromium sets itself (its GPU threads at nice -8 when run "
                             "as root: one machine serving and rendering)")
    args = parser.parse_args(argv)
    _check(parser, args)
    if args.what == "soak":
        r = soak(args.minutes or 10.0)
        print(f"live session on {r['task']}, recording on, {r['minutes']:g} min "
              f"({r['sim_minutes']:.1f} min of sim time, "
              f"{r['segments']} segments): RSS {r['rss_MB'][0]:.0f} -> {r['rss_MB'][1]:.0f} MB, growth "
              f"{r['rss_MB_per_min']:+.2f} MB/min after the first minute; threads {r['threads'][0]} at start, "
              f"{r['threads'][1]} at most, {r['threads'][2]} at the end; disk {r['disk_GB_per_hour']:.2f} GB per hour")
        return 0
    if args.what == "runs":
        return _runs(args)
    if args.what == "class":
        return _class(args)
    if args.what == "guests":
        return _guests()
    if args.what in ("flood", "churn"):
        return _flood(args)
    if args.what == "recordings":
        r = many_recordings(args.runs)
        print(f"{r['runs']} recorded runs in one process: " + ", ".join(
            f"after {k}: {th} threads, RSS {mb:.0f} MB" for k, (th, mb) in r["marks"].items()))
        return 0
    if args.what == "readers":
        rep = readers(args.minutes or 60.0)
        print(f"{rep['minutes']:g} min of live session (orientation task, 1080 Hz): {rep['file_GB']:.3f} GB, "
              f"written in {rep['write_s']:.0f} s")
        for name, (wall, peak, code) in (("inspect", rep["inspect"]), ("compare", rep["compare"])):
            print(f"opspace-lab {name:8s} {wall:6.1f} s, peak RSS {peak:6.0f} MB (exit {code})")
        print(f"merged file {rep['merged_GB']:.3f} GB")
        return 0
    if args.what == "load":
        r = load(args.clients, args.seconds)
        print(f"{r['clients']} websocket clients (camera + a gain change every 0.2 s each), recording on: real-time "
              f"factor {r['rtf']:.3f}, server process CPU {100 * r['cpu_cores']:.0f} % of one core, RSS "
              f"{r['rss_start_MB']:.0f} -> {r['rss_end_MB']:.0f} MB over {r['seconds']:.0f} s")
        return 0
    if args.what == "live":
        if not 1 <= args.arms <= 8:
            parser.error(f"--arms takes 1 to 8, got {args.arms}")
        return _live(args)
    return _recording(args)


def _class(args) -> int:
    from .compare import class_compare

    r = class_compare(args.minutes or 10.0, repeats=args.repeats)
    (rw, rm, rc), (cw, cm, cc) = r["runs"]["read once"], r["runs"]["compare"]
    print(f"{r['arms']} arms x {r['minutes']:g} min of live session (orientation task, 1080 Hz, synthetic rows): "
          f"{r['session_GB']:.3f} GB, written in {r['write_s']:.0f} s")
    print(f"{r['GB_per_arm_hour']:.3f} GB per arm-hour; of a segment's bytes: " + ", ".join(
        f"{e} {100 * x:.1f} %" for e, x in list(r["shares"].items())[:4]))
    print(f"reading its files once     {rw:6.1f} s, peak RSS {rm:5.0f} MB (exit {rc})")
    print(f"opspace-lab compare -o     {cw:6.1f} s, peak RSS {cm:5.0f} MB (exit {cc}): {r['ratio']:.2f} x reading "
          f"once; merged file {r['merged_MB']:.1f} MB (medians of {r['repeats']} interleaved pairs)")
    return 0


def _recording(args) -> int:
    """perf recording (the default): the recorder's cost per closed-loop step."""
    r = recording_overhead(repeats=args.repeats)
    print(f"{r['task']}, controller {r['controller']}, {r['steps']} steps ({r['sim_seconds']:.1f} s of sim time), "
          f"medians of {args.repeats} interleaved runs")
    print(f"closed-loop step                      {r['step_us']:7.1f} us")
    print(f"closed-loop step, recorded            {r['recorded_step_us']:7.1f} us")
    print(f"inside the recorder, per step         {r['recorder_us']:7.1f} us")
    print(f"recording cost: attributed            {100 * r['attributed']:7.1f} % of a step")
    print(f"recording cost: difference of medians {100 * r['difference']:7.1f} % of a step   "
          f"(file {r['file_MB']:.1f} MB)")
    return 0


def _flood(args) -> int:
    """perf flood and perf churn (perf/flood.py)."""
    from .flood import churn, flood

    if args.what == "churn":
        r = churn(clients=args.clients, seconds=args.seconds)
        print(f"{r['clients']} clients coming and going for {r['seconds']:g} s a round: " + "; ".join(
            f"{what}: {threads} threads, RSS {mb:.0f} MB" for what, threads, mb in r["marks"]))
        return 0
    if args.busy < 0 or args.silent < 0:
        raise SystemExit(f"--busy and --silent take integers >= 0, got {args.busy} and {args.silent}")
    r = flood(seconds=args.seconds, busy=args.busy, silent=args.silent)
    q, f = r["quiet"], r["flooded"]
    print(f"one laptop ({r['flooders']} camera flooders, {r['silent']} silent websockets; the lab took "
          f"{f['flooders_taken']} and {f['silent_taken']}, refused {f['refused']}, closed {f['closed']}) beside "
          f"{r['busy']} busy loops, {r['seconds']:g} s each: real-time factor {q['rtf']:.3f} -> {f['rtf']:.3f} -> "
          f"{r['after']:.3f} once it left (ratio {r['rtf_ratio']:.3f} to the mean without it); the instructor's "
          f"Pause shown in {max(q['pause_s']):.3f} s -> {max(f['pause_s']):.3f} s at most (of {len(f['pause_s'])} "
          "tries)")
    return 0


def _guests() -> int:
    """perf guests: controller 5 beside each misbehaving law, live (perf/guests.py)."""
    from .guests import AFTER, misbehaving

    print(f"controller 5 beside a law that misbehaves at t = {AFTER:g} s, in real time (the lab's thread):")
    print("| law | misbehaviour to replacement [s of sim time] | longest stall of the clock [s] | real-time "
          "factor |\n|---|---|---|---|")
    for r in misbehaving():
        took = "-" if r["to_replacement_s"] is None else f"{r['to_replacement_s']:.3f}"
        print(f"| {r['law']} | {took} | {r['longest_stall_s']:.3f} | {r['rtf']:.3f} |")
    return 0


def _runs(args) -> int:
    """perf runs: whole runs of figure8_slow against their steps, then many short runs, for ideal and sarcos."""
    for preset in ("ideal", "sarcos"):
        r = run_costs(preset=preset, repeats=args.repeats)
        if preset == "ideal":
            print(f"first run of this process: {r['first_run_s']:.2f} s; the step's kernels: {r['first_use']}")
        print(f"{r['preset']}, {r['task']}, controller {r['controller']}, {r['steps']} steps, medians of "
              f"{r['repeats']} interleaved repeats: whole run_experiment {1e3 * r['whole_s']:.1f} ms, its steps "
              f"{1e3 * r['steps_s']:.1f} ms, bare mj_steps {1e3 * r['bare_s']:.1f} ms: whole / steps "
              f"{r['whole_over_steps']:.3f}, steps / bare {r['steps_over_bare']:.2f}, set-up and result "
              f"{r['setup_ms']:.1f} ms a run")
        print(f"  {r['short_runs']} runs of {r['short']:g} s ({r['short_steps']} steps): "
              f"{r['short_whole_ms']:.1f} ms each (median), {r['short_over_steps']:.2f} x their steps")
    return 0


def _check(parser, args) -> None:
    """The counts >= 1 and the times in range, else argparse's error (exit 2) naming every value given."""
    if min([args.repeats, args.clients, *args.browsers]) < 1 or not args.seconds > 0 or not args.warmup >= 0:
        parser.error(f"--repeats, --clients and --browsers take integers >= 1, --seconds a time > 0 and --warmup a "
                     f"time >= 0; got --repeats {args.repeats}, --clients {args.clients}, --browsers "
                     f"{' '.join(map(str, args.browsers))}, --seconds {args.seconds:g}, --warmup {args.warmup:g}")


def _live(args) -> int:
    """perf live: each --browsers count, and with --law one arm of controller 5 and one of the law, each alone."""
    runs: list[tuple[list[int | LawSpec] | None, str]] = [(None, "")]
    if args.law:
        from ..control.external import parse_law

        law = parse_law(args.law)
        runs = [([5], "controller 5: "), ([law], f"{law.class_name}: ")]
    for n, (controllers, who) in ((n, run) for n in args.browsers for run in runs):
        r = live_rtf(n, args.seconds, arms=args.arms, browser_priority=args.browser_priority, warmup=args.warmup,
                     controllers=controllers, twins=args.twins, physics=args.physics)
        slowed = "" if r["speed"] >= 1.0 else f" (the lab slowed its clock to {r['speed']:.2f}x to keep up)"
        views = " with the physics views on" if r["physics"] else ""
        print(f"{who}{r['arms']} arm(s){' and their twins' if r['twins'] else ''}{views}, {r['browsers']} browser(s) "
              f"({r['clients']} clients, priority {r['browser_priority']}), recording on: real-time factor "
              f"{r['rtf']:.3f}{slowed}, server process CPU {100 * r['cpu_cores']:.0f} % of one core, the pages "
              f"{100 * r['browser_cores']:.0f} %, 3D view at {r['scene_rate']:.0f} Hz at the end, over "
              f"{r['seconds']:.0f} s; a bare mj_step in the simulation thread {r['bare_us']:.1f} us: the server's CPU "
              f"per plant-step {r['per_plant_step']:.2f} bare mj_steps ({r['plants']} plants)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
