"""`opspace-lab serve`: the browser lab. viser shows the arm and the GUI; every GUI callback only posts to the
lab's mailbox; a scene thread mirrors the lab's snapshots into the browser at SCENE_RATE, batched."""

from __future__ import annotations

import ipaddress
import math
import socket
import threading
import time
from pathlib import Path
from urllib.parse import quote

import numpy as np
import viser
import viser.uplot

from ..model.dynamics import param_sets
from ..model.robot import Robot, load_robot
from ..record.writer import MAX_RECORDING_GB
from .controls import BY_KEY, CONTROLLER_CHOICES, CONTROLS, GAINS, KNOBS, Control, with_options
from .gate import DRIVE_PATH, Gate
from .lab import LiveLab
from .scene import ArmScene

SCENE_RATE = 30.0  # [Hz]
NOTICE_LIFETIME = 10.0  # [s] a refusal notice stays this long, or until the next accepted change


def controller_number(choice: str) -> int:
    return int(str(choice).split(":", 1)[0])


class LabApp:
    """The viser server around a LiveLab: scene, GUI (built from controls.CONTROLS), drag-to-perturb, and the
    gate every incoming message passes."""

    def __init__(self, lab: LiveLab, server: viser.ViserServer, models: tuple[str, ...] = (), token: str | None = None,
                 allow_origins=()):
        """models: parameter files (e.g. from `identify fit`) offered in the model menu beside the robot's sets;
        token: the instructor token (None: every browser drives); allow_origins: other origins whose pages may
        connect."""
        self.lab, self.server, self.robot = lab, server, lab.robot
        self.models = tuple(str(m) for m in models)
        self._stop = threading.Event()
        self._scene_thread: threading.Thread | None = None
        self._notice_time = 0.0
        self.token_fields: dict[int, object] = {}  # client id -> that browser's own "Instructor token" field
        self.scene = ArmScene(server, lab.runner.sim)
        for body, handle in self.scene.links.items():
            self._make_draggable(handle, body)
        self._build_gui()
        self.gate = Gate(server, {h._impl.uuid: (c, h) for c, h in self._handles}, {h.name for h in self.scene.links.values()},
                         self._refuse, token, allow_origins)
        server.on_client_connect(self._client_connected)
        server.on_client_disconnect(self._client_gone)

    def _client_connected(self, client) -> None:
        if not self.gate.origin_allowed(client.client_id):
            return
        if self.gate.token is None:
            return
        field = client.gui.add_text("Instructor token", "", hint="enter the token to drive the lab")
        self.token_fields[client.client_id] = field

        @field.on_update
        def _(event) -> None:
            if self.gate.present_token(client.client_id, field.value):
                field.disabled = True
                field.value = "accepted: this browser drives the lab"

    def _client_gone(self, client) -> None:
        self.gate.forget(client.client_id)
        self.token_fields.pop(client.client_id, None)
        self.lab.mailbox.post("client_gone", client.client_id)

    def _make_draggable(self, handle, body: str) -> None:
        post = self.lab.mailbox.post

        @handle.on_drag
        async def _(event) -> None:  # async: viser keeps the phases of one drag in order
            if event.phase == "start":
                post("drag_start", event.client_id, body, np.array(event.start_position), np.array(event.end_position))
            elif event.phase == "update":
                post("drag_update", event.client_id, np.array(event.end_position))
            else:
                post("drag_end", event.client_id)

    # -- GUI --------------------------------------------------------------------------------------------------
    def _build_gui(self) -> None:
        gui, lab = self.server.gui, self.lab
        gui.configure_theme(control_width="large")
        gui.add_markdown("**opspace-lab**: Nakanishi et al. (IJRR 2008) on the Sarcos Master Arm. "
                         "Drag any link to push the arm.")
        self.status = gui.add_markdown("starting ...")
        self.notice = gui.add_markdown("")
        initial = {"controller": CONTROLLER_CHOICES[lab.settings.controller - 1], "task": lab.settings.task,
                   "drag_k": lab.settings.drag_stiffness, "record": lab.record}
        models = ("preset's", *param_sets(self.robot), *self.models)
        self._handles = []
        folders: dict[str, list[Control]] = {}
        for c in CONTROLS:
            folders.setdefault(c.folder, []).append(with_options(c, models) if c.key == "model" else c)
        for folder, controls in folders.items():
            with gui.add_folder(folder):
                for c in controls:
                    handle = self._add(c, initial.get(c.key, c.initial))
                    setattr(self, c.key, handle)
                    self._handles.append((c, handle))
                    if c.key == "record":
                        self.record_file = gui.add_text("File", str(lab.recording_path or ""), disabled=True)
        self.gains = {name: getattr(self, name) for name in GAINS}
        self.knobs = {name: getattr(self, name) for name in KNOBS}
        self.plot = gui.add_uplot(
            data=(np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2)),
            series=(viser.uplot.Series(label="t [s]"),
                    viser.uplot.Series(label="|e_p| [mm]", stroke="#d62728", width=1.5),
                    viser.uplot.Series(label="|e_o| x1000", stroke="#1f77b4", width=1.5),
                    viser.uplot.Series(label="elbow [mm]", stroke="#2ca02c", width=1.5)),
            scales={"x": viser.uplot.Scale(time=False, auto=True), "y": viser.uplot.Scale(auto=True)},
            title="errors and elbow displacement", aspect=1.6)
        self._sync_gain_sliders()
        for c, handle in self._handles:
            self._on_accept(c, handle)

    def _add(self, c: Control, value):
        gui = self.server.gui
        if c.kind == "dropdown":
            return gui.add_dropdown(c.label, c.options, initial_value=value)
        if c.kind == "slider":
            return gui.add_slider(c.label, c.lo, c.hi, c.step, value)
        if c.kind == "number":
            return gui.add_number(c.label, value, min=c.lo, max=c.hi, step=c.step)
        if c.kind == "checkbox":
            return gui.add_checkbox(c.label, bool(value))
        if c.kind == "buttons":
            return gui.add_button_group(c.label, c.options)
        return gui.add_button(c.label)

    def _on_accept(self, c: Control, handle) -> None:
        """What an accepted value does: one mailbox command (the gate has checked the value already)."""
        post, key = self.lab.mailbox.post, c.key

        def act(value) -> None:
            if key == "controller":
                post("controller", controller_number(value))
                self._sync_gain_sliders(controller_number(value))
            elif key in ("task", "setting", "preset"):
                post(key, value)
                self._sync_gain_sliders(setting=value if key == "setting" else None)
            elif key == "speed":
                post("speed", value)
            elif key == "run_buttons" and value == "Reset":
                post("reset")
            elif key == "run_buttons":
                post("pause", value == "Pause")
            elif key == "push":
                post("push")
            elif key in GAINS:
                post("gain", key, value)
            elif key == "kqd_scale":
                post("gain", "Kqd_scale", value)
            elif key == "drag_k":
                post("drag_stiffness", value)
            elif key == "model":
                post("params", value)
            elif key == "rate":
                post("knob", "control_rate", float(value))
            elif key in KNOBS:
                post("knob", key, value)
            elif key == "record":
                post("record", bool(value))

        if c.kind in ("button", "buttons"):
            @handle.on_click
            def _(event) -> None:
                self._accepted()
                act(handle.value)
        else:
            @handle.on_update
            def _(event) -> None:
                if self._syncing:
                    return
                self._accepted()
                act(handle.value)

    _syncing = False

    def _refuse(self, text: str) -> None:
        """One notice per refusal (the latest), cleared by the next accepted change or after NOTICE_LIFETIME."""
        self.notice.content = f"**Refused:** {text}"
        self._notice_time = time.monotonic()

    def _accepted(self) -> None:
        if self._notice_time:
            self.notice.content = ""
            self._notice_time = 0.0

    def _sync_gain_sliders(self, number: int | None = None, setting: str | None = None) -> None:
        """Show the paper's gains of the (new) controller on the sliders; a switch starts from them."""
        from ..control.gains import paper_gains

        number = number or self.lab.settings.controller
        g = paper_gains(number, setting or self.lab.settings.setting, self.robot)
        self._syncing = True
        try:
            for name, handle in self.gains.items():
                v = float(np.atleast_1d(getattr(g, name))[0])
                c = BY_KEY[name]
                handle.value = min(max(v, c.lo), c.hi)
            self.kqd_scale.value = 1.0
        finally:
            self._syncing = False

    # -- the scene thread -------------------------------------------------------------------------------------
    def start(self) -> None:
        self._scene_thread = threading.Thread(target=self._scene_loop, name="opspace-lab-scene", daemon=True)
        self._scene_thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._scene_thread is not None:
            self._scene_thread.join(timeout=2)

    def _scene_loop(self) -> None:
        frame = 0
        while not self._stop.is_set():
            t0 = time.monotonic()
            try:
                self.update_scene(frame)
            except Exception as err:  # a glitch in drawing must never stop the lab
                self.notice.content = f"scene update failed: {type(err).__name__}: {err}"
            if self._notice_time and time.monotonic() - self._notice_time > NOTICE_LIFETIME:
                self._accepted()
            frame += 1
            self._stop.wait(max(0.0, 1.0 / SCENE_RATE - (time.monotonic() - t0)))

    def update_scene(self, frame: int = 0) -> None:
        """Mirror one snapshot of the lab into the browser, in one batched message."""
        snap = self.lab.snapshot()
        st = snap.status
        with self.server.atomic():
            self.scene.update(snap, trace=frame % 2 == 0)
            if frame % 6 == 0 and len(snap.history) > 1:
                H = snap.history
                self.plot.data = (H[:, 0], 1000 * H[:, 1], 1000 * H[:, 2], 1000 * H[:, 3])
            if frame % 10 == 0:
                warn = ""
                if st["rtf"] < 0.98 and not st["paused"]:
                    warn = f" **Running at {st['rtf']:.2f}x real time (the machine cannot keep up).**"
                msgs = "  \n".join(st["messages"][-2:])
                self.status.content = (
                    f"t = {st['t']:.1f} s, real-time factor {st['rtf']:.2f}, saturated steps {st['saturated']}"
                    f"{', paused' if st['paused'] else ''}{', dragging' if st['dragging'] else ''}.{warn}"
                    + (f"  \n{msgs}" if msgs else ""))
                self.record_file.value = st["recording"] or "(not recording)"
                if self.record.value != self.lab.record:  # the lab stopped recording (e.g. the disk is full)
                    self._syncing = True
                    try:
                        self.record.value = self.lab.record
                    finally:
                        self._syncing = False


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
          allow_inconsistent: bool = False, max_recording_gb: float = MAX_RECORDING_GB):
    """Start the lab; returns (app, lab, server) if not `block`, else runs until SIGINT / SIGTERM. models: extra
    parameter files for the model menu; token: the instructor token (None: every browser drives); allow_origins:
    other origins (scheme://host:port) whose pages may open the lab's websocket; max_recording_gb: the disk
    budget of the session's recordings."""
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
    lab = LiveLab(robot, recordings, max_recording_gb=max_recording_gb)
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


def shutdown(app: LabApp, lab: LiveLab, server: viser.ViserServer) -> None:
    """Stop drawing, stop and finalise the run's recording, close the server."""
    app.stop()
    lab.stop()
    server.stop()
    if lab.session_dir is not None:
        print(f"recordings of this session: {lab.session_dir} ({len(lab.segments)} segments, index.json)")
