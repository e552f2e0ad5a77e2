"""`opspace-lab serve`: the checks before the lab starts (port, token, origins, the address it binds: preflight;
recordings folder, parameter files), the step chosen (compiled, or the reference step while it is built), the Lab
and its LabApp on a viser server behind the door (door.py), what the terminal says (the URLs, the watchers' QR
code; never the token), the orderly shutdown."""

from __future__ import annotations

import ipaddress
import math
import threading
from collections.abc import Mapping
from pathlib import Path

import viser

from ..live.lab import Lab, parse_controllers
from ..live.status import Teaching
from ..model.robot import Robot, load_robot
from ..record.writer import MAX_RECORDING_GB
from ..run.step import Builder, Progress, bar
from .addresses import Budgets
from .app import LabApp
from .door import Door
from .preflight import check_bind, check_origins, check_token
from .reach import interface_addresses, qr_text, served_hosts


def is_loopback(host: str) -> bool:
    """localhost, all of 127.0.0.0/8 and ::1."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def url(host: str, port: int) -> str:
    """http://host:port, with an IPv6 address in brackets."""
    h = host.strip("[]")
    return f"http://[{h}]:{port}" if ":" in h else f"http://{h}:{port}"


def network_addresses(ipv6: bool = False) -> list[str]:
    """This machine's non-loopback addresses, read from its interfaces (what another machine on the network would
    open; the host name's lookup often gives 127.0.0.1 only)."""
    return interface_addresses(ipv6)


def bind_warning(host: str, token: str | None = None) -> str | None:
    """The warning printed when the lab listens beyond this machine."""
    if is_loopback(host):
        return None
    if token:
        return (f"WARNING: serving on {host}: anyone who can reach this machine on the network can watch; only a "
                "browser that enters the instructor token drives the arm.")
    return (f"WARNING: serving on {host} without an instructor token: anyone who can reach this machine on the "
            "network can drive the arm (an instructor token, in OPSPACE_LAB_TOKEN, --token-file PATH or "
            "--token-prompt, lets only the instructor drive).")


def check_port(port) -> int:
    if isinstance(port, bool) or not isinstance(port, int) or not 1 <= port <= 65535:
        raise ValueError(f"port {port!r} is not a TCP port; allowed: 1 to 65535")
    return port


def check_recordings(path: str | Path) -> Path:
    """The recordings folder, created if need be; an error naming it if it cannot be written."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".opspace-lab-write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as err:
        raise ValueError(f"recordings folder {str(path)!r} cannot be written ({err.strerror or err})") from None
    return path


def check_models(paths, robot: Robot, allow_inconsistent: bool = False) -> tuple[str, ...]:
    """Parameter files for the model menu, read and checked here, so that a bad one is an error naming the file
    before the server starts. A physically inconsistent set (Appendix B) is refused unless allow_inconsistent
    (OLS estimates are, and showing what they do to the controllers is a lesson)."""
    from ..model.params import load_params, physical_problems

    for path in paths:
        problems = physical_problems(load_params(path, robot.joint_names))
        if problems and not allow_inconsistent:
            raise ValueError(f"parameter file {str(path)!r} is physically inconsistent: {'; '.join(problems[:3])}"
                             + (f" (and {len(problems) - 3} more)" if len(problems) > 3 else "")
                             + "; pass --allow-inconsistent to offer it anyway")
    return tuple(str(p) for p in paths)


def serve(host: str = "127.0.0.1", port: int = 8080, recordings: str | Path | None = "recordings",
          robot: Robot | None = None, block: bool = True, models=(), token: str | None = None, allow_origins=(),
          allow_inconsistent: bool = False, max_recording_gb: float = MAX_RECORDING_GB, controllers=None,
          syllabus: Mapping[str, Teaching] | None = None, lesson: str | None = None, budgets: Budgets | None = None):
    """Start the lab; returns (app, lab, server) if not `block`, else runs until SIGINT / SIGTERM. models: extra
    parameter files for the model menu; token: the instructor token (None: every browser drives); allow_origins:
    other origins (scheme://host:port) whose pages may open the lab's websocket; max_recording_gb: the disk
    budget of the session's recordings; controllers: one arm per controller, side by side (None: one arm of
    controller 5); syllabus: the lessons the page's menu offers (lessons.live.syllabus); lesson: one of them to
    open at (its first step's arms in place of `controllers`); budgets: what one address may take (Budgets)."""
    import signal

    robot = robot or load_robot()
    check_port(port)
    token, allow_origins = check_token(token), check_origins(allow_origins)
    check_bind(host, port)
    if recordings is not None:
        check_recordings(recordings)
    models = check_models(models, robot, allow_inconsistent)
    if not (isinstance(max_recording_gb, (int, float)) and max_recording_gb > 0 and math.isfinite(max_recording_gb)):
        raise ValueError(f"--max-recording-gb must be a positive number of GB, got {max_recording_gb!r}")
    warning = bind_warning(host, token)
    if warning:
        print(warning, flush=True)
    if lesson is not None and lesson not in (syllabus or {}):
        raise ValueError(f"lesson {lesson!r}: allowed {', '.join(syllabus or {}) or 'none (no syllabus given)'}")
    parse_controllers(controllers or (5,))  # a bad value is an error at once, before anything starts
    builder = choose_step()
    done = threading.Event()
    if block:  # from here a SIGTERM or Ctrl-C waits for the lab to be up, then shuts it down in order
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: done.set())
    try:
        lab = Lab(robot, controllers or (5,), recordings, max_recording_gb=max_recording_gb, syllabus=syllabus,
                  lesson=lesson, build=builder)
    except BaseException:
        if builder is not None:
            builder.stop()
        raise
    try:
        app, server = _open(lab, host, port, models, token, allow_origins, budgets)
    except BaseException:
        lab.stop()
        raise
    lab.start()
    app.start()
    if not block:
        return app, lab, server
    while not done.wait(0.5):
        pass
    shutdown(app, lab, server)
    return None


def choose_step() -> Builder | None:
    """The arms' step (run.step.prepare), said in the terminal: the compiled step from numba's cache, or, after
    a fresh install, the reference step at once while a child process builds the compiled one (run.step.Builder;
    the lab takes it over when it is done, live/stepping.py). Returns that build, or None."""
    from ..model import compiled
    from ..run import step

    step.prepare(say=False)
    if compiled.running() == compiled.COMPILED:
        print(f"the closed-loop step: compiled ({step.describe_first_use()})", flush=True)
        return None
    if step.step_choice() == "reference":
        print("the closed-loop step: the reference step (OPSPACE_LAB_STEP=reference)", flush=True)
        return None
    print("the closed-loop step: the reference step (Python) from the start, while numba compiles the step in the "
          "background (once per installation, 2-3 minutes on two cores); the arms take it over when it is done",
          flush=True)

    def said(p: Progress) -> None:
        print(f"  compiling {bar(p.done, p.total, p.what)}" if p.done < p.total else "  compiled: full speed",
              flush=True)

    return Builder(on_progress=said)


def _open(lab: Lab, host: str, port: int, models, token, allow_origins,
          budgets: Budgets | None = None) -> tuple[LabApp, viser.ViserServer]:
    """The viser server behind the door (Host pinned to the addresses it is bound to), the lab's GUI on it, and
    what the terminal says: the URLs, the watchers' QR code, how the instructor drives (never the token)."""
    everywhere = host in ("0.0.0.0", "::")
    addresses = network_addresses(ipv6=host == "::") if everywhere else []
    door = Door(served_hosts(host, addresses), allow_origins, budgets)
    server = door.open(host, port)
    bound = server.get_port()
    others = [] if is_loopback(host) else (addresses if everywhere else [host])
    watch = [url(a, bound) for a in others]
    app = LabApp(lab, server, models, token=token, door=door, watch_urls=watch)
    if host in ("0.0.0.0", "localhost") or (is_loopback(host) and ":" not in host):
        shown = "localhost"
    else:
        shown = "::1" if host == "::" else host
    print(f"opspace-lab serving at {url(shown, bound)}  (bound to {host}; Ctrl-C to stop)", flush=True)
    if bound != port:  # viser takes the next free port: say which, before anyone opens the one asked for
        print(f"  port {port} is busy: the lab took port {bound}, the next free one", flush=True)
    for u in watch:
        print(f"  on the network: {u}", flush=True)
    if everywhere and not watch:
        print("  (no network address found on this machine's interfaces: only this machine reaches the lab)")
    if watch:
        print(f"  students open {watch[0]} (this QR code; it is on the instructor's page too):", flush=True)
        print(qr_text(watch[0]), flush=True)
    if token:
        print("  instructor: open the lab's URL, unfold the panel's 'Instructor: drive the lab' folder (under Run), "
              "enter the token in its 'Instructor token' field and press Drive; every other browser watches",
              flush=True)
    return app, server


def shutdown(app: LabApp, lab: Lab, server: viser.ViserServer) -> None:
    """Stop drawing, stop and finalise the run's recording, close the server."""
    app.stop()
    lab.stop()
    server.stop()
    if lab.session.dir is not None:
        print(f"recordings of this session: {lab.session.dir} ({len(lab.session.segments)} segments, index.json)")
