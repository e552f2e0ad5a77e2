"""Benchmarks, reported as ratios from one run (the tests assert none of them):

    python -m opspace_lab.perf        the cost of recording, as a fraction of a closed-loop step
    python -m opspace_lab.perf live   the browser lab's real-time factor and CPU with 1 and 3 browsers (--twins:
                                      each arm also steps an unpushed copy of itself; --physics: the page's
                                      ghost twins, inertia ellipsoids and 5's leak arrow on)
    python -m opspace_lab.perf load   the same with 25 websocket clients changing a gain 5 times a second each
    python -m opspace_lab.perf soak   a 10-minute live session with recording on: RSS, threads, disk per minute
    python -m opspace_lab.perf recordings   200 recorded runs in one process: threads and RSS
    python -m opspace_lab.perf readers      inspect and compare on an hour of live session: peak RSS and time
    python -m opspace_lab.perf class  compare of an eight-arm 10-minute session against reading its files once
    python -m opspace_lab.perf runs   whole runs against their steps and bare mj_steps: the set-up's bill
    python -m opspace_lab.perf guests controller 5 beside a law that misbehaves mid-run: replacement, stall, RTF
    python -m opspace_lab.perf flood  one laptop (10 camera flooders, 700 silent websockets) against the lab's
                                      real-time factor and the instructor's Pause round trip (--busy N loops beside)
    python -m opspace_lab.perf churn  30 clients coming and going: the server's threads and memory after

(`opspace-lab bench --perf` gives each controller's closed-loop step against a bare mj_step, and an own law's guest
round trip.) This package sits at
the command line's level: it drives the server as well as the studies. Its modules: live (browsers and websocket
clients on a served lab), memory (a long session, many recorded runs), reading (the readers on an hour's file),
compare (compare of an eight-arm session), procfs (what /proc says of a process), guests (laws that misbehave,
live), flood (one laptop against the class), pages and laptop (the headless browsers' and the flooding laptop's
scripts, each run as a process of its own) and __main__ (the command line above). Each imports the lab's heavy
parts only when a benchmark runs."""

from .live import live_rtf, load
from .memory import many_recordings, soak
from .reading import hour_file, readers

__all__ = ["hour_file", "live_rtf", "load", "many_recordings", "readers", "soak"]
