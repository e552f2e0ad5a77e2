"""`opspace-lab serve`: the checks before the lab starts (port, recordings folder, parameter files, the address it
binds), the Lab and its LabApp on a viser server, what the terminal says, and the orderly shutdown."""

from __future__ import annotations

import ipaddress
import math
import socket
import threading
from pathlib import Path
from urllib.parse import quote

import viser

from ..model.robot import Robot, load_robot
from ..record.writer import MAX_RECORDING_GB
from .app import LabApp
from .gate import DRIVE_PATH
from .lab import Lab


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


def instructor_url(host: str, port: int, token: str) -> str:
    """The page whose websocket presents the token (viser's ?websocket= parameter names the socket to open)."""
    ws = url(host, port).replace("http://", "ws://", 1) + DRIVE_PATH + quote(token, safe="")
    return f"{url(host, port)}/?websocket={ws}"


def network_addresses() -> list[str]:
    """This machine's non-loopback IPv4 addresses (what another machine on the network would open)."""
    try:
        found = socket.getaddrinfo(socket.gethostname(), None, socket.AF_INET)
    except OSError:
        return []
    return sorted({a[4][0] for a in found if not ipaddress.ip_address(a[4][0]).is_loopback})


def bind_warning(host: str, token: str | None = None) -> str | None:
    """The warning printed when the lab listens beyond this machine."""
    if is_loopback(host):
        return None
    if token:
        return (f"WARNING: serving on {host}: anyone who can reach this machine on the network can watch; only a "
                "browser that enters the instructor token drives the arm.")
    return (f"WARNING: serving on {host} without an instructor token: anyone who can reach this machine on the "
            "network can drive the arm (serve --token T, or OPSPACE_LAB_TOKEN, lets only the instructor drive).")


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
          allow_inconsistent: bool = False, max_recording_gb: float = MAX_RECORDING_GB, controllers=None):
    """Start the lab; returns (app, lab, server) if not `block`, else runs until SIGINT / SIGTERM. models: extra
    parameter files for the model menu; token: the instructor token (None: every browser drives); allow_origins:
    other origins (scheme://host:port) whose pages may open the lab's websocket; max_recording_gb: the disk
    budget of the session's recordings; controllers: one arm per controller, side by side (None: one arm of
    controller 5)."""
    import signal

    robot = robot or load_robot()
    check_port(port)
    if recordings is not None:
        check_recordings(recordings)
    models = check_models(models, robot, allow_inconsistent)
    warning = bind_warning(host, token)
    if warning:
        print(warning, flush=True)
    if not (isinstance(max_recording_gb, (int, float)) and max_recording_gb > 0 and math.isfinite(max_recording_gb)):
        raise ValueError(f"--max-recording-gb must be a positive number of GB, got {max_recording_gb!r}")
    lab = Lab(robot, controllers or (5,), recordings, max_recording_gb=max_recording_gb)
    server = viser.ViserServer(host=host, port=port, verbose=False)
    app = LabApp(lab, server, models, token=token, allow_origins=allow_origins)
    lab.start()
    app.start()
    bound = server.get_port()
    if host in ("0.0.0.0", "localhost") or (is_loopback(host) and ":" not in host):
        shown = "localhost"
    else:
        shown = "::1" if host == "::" else host
    print(f"opspace-lab serving at {url(shown, bound)}  (bound to {host}; Ctrl-C to stop)", flush=True)
    others = [] if is_loopback(host) else (network_addresses() if host in ("0.0.0.0", "::") else [host])
    for address in others:
        print(f"  on the network: {url(address, bound)}", flush=True)
    if token:
        for address in [shown, *others]:
            print(f"  instructor (drives): {instructor_url(address, bound, token)}", flush=True)
        print("  viewers (watch): the URLs above; a viewer becomes the instructor by entering the token in its "
              "panel's 'Instructor token' field", flush=True)
    if not block:
        return app, lab, server
    done = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: done.set())
    while not done.wait(0.5):
        pass
    shutdown(app, lab, server)
    return None


def shutdown(app: LabApp, lab: Lab, server: viser.ViserServer) -> None:
    """Stop drawing, stop and finalise the run's recording, close the server."""
    app.stop()
    lab.stop()
    server.stop()
    if lab.session.dir is not None:
        print(f"recordings of this session: {lab.session.dir} ({len(lab.session.segments)} segments, index.json)")
