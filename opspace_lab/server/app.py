"""`opspace-lab serve`: the browser lab. viser shows the arm and the GUI; every GUI callback only posts to the
lab's mailbox; a scene thread mirrors the lab's snapshots into the browser at SCENE_RATE, batched."""

from __future__ import annotations

import contextlib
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

from ..control.catalog import CONTROLLERS, LESSONS
from ..model.dynamics import param_sets
from ..model.robot import Robot, load_robot
from ..record.compare import PALETTE
from ..record.writer import MAX_RECORDING_GB
from ._viser_compat import handle_uuid
from .controls import BY_KEY, CONTROLLER_CHOICES, CONTROLS, GAINS, KNOBS, Control, with_options
from .gate import DRIVE_PATH, Gate
from .lab import LiveLab
from .scene import ArmRow, ArmScene, arm_label, frame_arms
from .sides import SideBySide

SCENE_RATE = 30.0  # [Hz]
SIDE_SCENE_RATE = 15.0  # [Hz] with several arms, at most: the scene's messages grow with arms x browsers and share
#                         the physics' core, so the rate adapts (LabApp._adapt_scene_rate) down to MIN_SIDE_SCENE_RATE
MIN_SIDE_SCENE_RATE = 8.0  # [Hz]
RATE_CHECK = 2.0  # [s] of wall time between two adaptations of the scene rate
JOINT_MOTION = {"R_SFE": "shoulder flexion/extension", "R_SAA": "shoulder abduction/adduction",
                "R_HR": "humeral rotation", "R_EB": "elbow flexion/extension", "R_WR": "wrist supination/pronation",
                "R_WFE": "wrist flexion/extension", "R_WAA": "wrist abduction/adduction"}  # robots/.../README.md
PANEL_NOTICE_LIFETIME = 10.0  # [s] the panel's notice (a refusal, a clicked link) stays this long, or until the
#                               next accepted change (the lab's own notices: lab.NOTICE_LIFETIME)


def controller_number(choice: str) -> int:
    return int(str(choice).split(":", 1)[0])


def _short_path(path: str | None) -> str:
    """A recording's session folder and file name (the full path is in the server's log and index.json)."""
    if not path:
        return "(not recording)"
    p = Path(path)
    return f"{p.parent.name}/{p.name}"


def arm_color(arm: int) -> tuple[int, int, int]:
    return PALETTE[arm % len(PALETTE)]


class LabApp:
    """The viser server around a LiveLab, or a SideBySide of several: scene, GUI (built from controls.CONTROLS),
    drag-to-perturb, and the gate every incoming message passes."""

    def __init__(self, lab: LiveLab | SideBySide, server: viser.ViserServer, models: tuple[str, ...] = (),
                 token: str | None = None, allow_origins=()):
        """models: parameter files (e.g. from `identify fit`) offered in the model menu beside the robot's sets;
        token: the instructor token (None: every browser drives); allow_origins: other origins whose pages may
        connect."""
        self.core, self.server = lab, server
        self.sides = lab if isinstance(lab, SideBySide) else None
        self.arms = lab.arms if self.sides else [lab]
        self.robot = self.arms[0].robot
        self.models = tuple(str(m) for m in models)
        self._stop = threading.Event()
        self._scene_thread: threading.Thread | None = None
        self._notice_time = 0.0
        self.scene_rate = SCENE_RATE if not self.sides else SIDE_SCENE_RATE
        self._rate_mark = time.monotonic()
        self.token_fields: dict[int, object] = {}  # client id -> that browser's own "Instructor token" field
        self._drag_arm: dict[int, int] = {}  # client -> the arm its present drag grabbed (side by side)
        if self.sides:  # the links of every arm as batched meshes, one instance per arm
            self.row = ArmRow(server, [a.runner.sim for a in self.arms], [a.settings.controller for a in self.arms])
            self.scenes, links = self.row.arms, self.row.links
        else:
            frame_arms(server)
            self.scenes = [ArmScene(server, lab.runner.sim)]
            links = self.scenes[0].links
        self.scene = self.scenes[0]
        for body, handle in links.items():
            self._make_draggable(handle, body)
            # a clickable link is outlined by viser while the pointer is over it: the grabbable parts show
            if self.sides:
                self._make_selectable(handle)
            else:
                self._make_named(handle, body)
        self._build_gui()
        links = {h.name for h in links.values()}
        self.gate = Gate(server, {handle_uuid(h): (c, h) for c, h in self._handles}, links, self._refuse, token,
                         allow_origins)
        server.on_client_connect(self._client_connected)
        server.on_client_disconnect(self._client_gone)

    def _client_connected(self, client) -> None:
        if not self.gate.origin_allowed(client.client_id):
            return
        if self.sides:
            self.core.mailbox.post("client_joined")
        if self.gate.token is None:
            return
        field = client.gui.add_text("Instructor token", "", hint="enter the token to drive the lab")
        self.token_fields[client.client_id] = field

        @field.on_update
        def _(event) -> None:
            if self.gate.present_token(client.client_id, field.value):
                field.disabled = True
                field.value = "accepted: this browser drives the lab"

    @property
    def lab(self) -> LiveLab:
        """The arm the GUI's controller and gains act on (the only one, or the selected one)."""
        return self.sides.lab if self.sides else self.core

    def _client_gone(self, client) -> None:
        self._drag_arm.pop(client.client_id, None)
        self.gate.forget(client.client_id)
        self.token_fields.pop(client.client_id, None)
        self.core.mailbox.post("client_gone", client.client_id)

    def _arm_of(self, event) -> int | None:
        """The arm of a side-by-side link event: its batched mesh's instance (None: not one of the arms')."""
        i = event.instance_index
        return i if isinstance(i, int) and not isinstance(i, bool) and 0 <= i < len(self.scenes) else None

    def _make_selectable(self, handle) -> None:
        """A click on one of an arm's links selects that arm (its controller and gains on the panel)."""

        @handle.on_click
        def _(event) -> None:
            arm = self._arm_of(event)
            if arm is None:
                return
            self.core.mailbox.post("select", arm)
            with self._quietly():
                self.arm.value = f"arm {arm + 1}"
            self._show_arm(arm)

    def _make_named(self, handle, body: str) -> None:
        """A click on a link of the one arm names it and says how to push it."""

        @handle.on_click
        def _(event) -> None:
            motion = JOINT_MOTION.get(body)
            what = f"**{body}**, the link its {motion} joint turns" if motion else f"**{body}**"
            self.notice.content = f"{what}: press on it and drag to push the arm (a spring pulls it along)."
            self._notice_time = time.monotonic()

    def _make_draggable(self, handle, body: str) -> None:
        post = self.core.mailbox.post

        @handle.on_drag
        async def _(event) -> None:  # async: viser keeps the phases of one drag in order
            if event.phase == "start":
                arm = self._arm_of(event) if self.sides else 0
                if arm is None:
                    return
                self._drag_arm[event.client_id] = arm
                which = (arm,) if self.sides else ()  # a side-by-side lab is told which arm was grabbed
                offset = self.scenes[arm].offset  # scene positions -> the arm's own (each stands at its offset)
                post("drag_start", event.client_id, body, np.array(event.start_position) - offset,
                     np.array(event.end_position) - offset, *which)
            elif event.client_id not in self._drag_arm:
                return
            elif event.phase == "update":
                offset = self.scenes[self._drag_arm[event.client_id]].offset
                post("drag_update", event.client_id, np.array(event.end_position) - offset)
            else:
                self._drag_arm.pop(event.client_id, None)
                post("drag_end", event.client_id)

    # -- GUI --------------------------------------------------------------------------------------------------
    def _build_gui(self) -> None:
        gui, lab = self.server.gui, self.lab
        gui.configure_theme(control_width="large")
        gui.add_markdown("**opspace-lab**: Nakanishi et al. (IJRR 2008) on the Sarcos Master Arm. "
                         + ("**Drag a link of the arm** (its light parts; the grey pedestal is fixed) to push it."
                            if not self.sides else "One arm per controller, the same task on one clock. **Drag a "
                            "link of any arm** to push every arm."))
        self.status = gui.add_markdown("starting ...")
        self.notice = gui.add_markdown("")
        self._build_plots()
        gui.add_markdown("Scene: *grey band* the desired path, *orange* the hand's trace (last 8 s), *green ball* "
                         "the target, *red arrow* a push.")
        self.lesson = gui.add_markdown("")
        self._lesson_for = None
        initial = {"controller": CONTROLLER_CHOICES[lab.settings.controller - 1], "task": lab.settings.task,
                   "drag_k": lab.settings.drag_stiffness, "record": lab.record}
        models = ("preset's", *param_sets(self.robot), *self.models)
        self._handles = []
        folders: dict[str, list[Control]] = {}
        controls = CONTROLS
        if self.sides:  # which arm the controller and gains act on, and whether a drag pushes every arm
            arms = tuple(f"arm {i + 1}" for i in range(len(self.arms)))
            controls = (Control("arm", "Run", "Arm (controller, gains)", "dropdown", arms, initial=arms[0]),
                        Control("mirror", "Run", "A drag pushes every arm", "checkbox", initial=True), *CONTROLS)
        for c in controls:
            folders.setdefault(c.folder, []).append(with_options(c, models) if c.key == "model" else c)
        for folder, controls in folders.items():
            with gui.add_folder(folder, expand_by_default=folder in ("Run", "Recording")):  # the plots in view
                for c in controls:
                    handle = self._add(c, initial.get(c.key, c.initial))
                    setattr(self, c.key, handle)
                    self._handles.append((c, handle))
                    if c.key == "record":
                        self.record_file = gui.add_text("File", str(lab.recording_path or ""), disabled=True)
        self.gains = {name: getattr(self, name) for name in GAINS}
        self.knobs = {name: getattr(self, name) for name in KNOBS}
        self._sync_gain_sliders()
        for c, handle in self._handles:
            self._on_accept(c, handle)

    PLOTS = (("hand position error [mm]", 1000.0), ("orientation error [deg]", None),
             ("elbow displacement [mm] from the start of this task cycle", 1000.0))

    # A live plot's legend shows its newest sample: uPlot's cursor starts far right of the plot (so on every data
    # push the legend reads the last index), and the plot area takes no pointer events, since a hover would move
    # the cursor and leaving the plot would blank the legend ("--") until the chart is made anew.
    LIVE_CURSOR = {"left": 100_000, "top": 0}
    LIVE_LEGEND_CSS = ("<style>.uplot .u-over { pointer-events: none; } "
                       ".uplot .u-legend .u-value { font-size: 15px; font-weight: 600; color: #222; }</style>")

    def _build_plots(self) -> None:
        """One plot per quantity, each on its own axis, one line per arm (in its label's colour), the current
        values in the legend; with several arms, the leaderboard below."""
        gui, n = self.server.gui, len(self.arms)
        gui.add_html(self.LIVE_LEGEND_CSS)
        self.plots = []
        for title, _ in self.PLOTS:
            series = (viser.uplot.Series(label="t [s]"),) + tuple(
                viser.uplot.Series(label="now" if not self.sides else f"arm {i + 1}",
                                   stroke="#%02x%02x%02x" % (arm_color(i) if self.sides else (214, 39, 40)),
                                   width=2.0) for i in range(n))
            self.plots.append(gui.add_uplot(
                data=tuple(np.zeros(2) for _ in range(n + 1)), series=series,
                scales={"x": viser.uplot.Scale(time=False, auto=True), "y": viser.uplot.Scale(auto=True)},
                cursor=self.LIVE_CURSOR, title=title, aspect=3.0))
        self.leaderboard = gui.add_markdown("") if self.sides else None

    def _draw_plots(self, snaps) -> None:
        """The arms' histories on the plots (on the first arm's sample times); the orientation plot only for an
        orientation task."""
        if not all(len(s.history) > 1 for s in snaps):
            return
        t = snaps[0].history[:, 0]
        for col, ((_, scale), plot) in enumerate(zip(self.PLOTS, self.plots), start=1):
            lines = []
            for s in snaps:
                y = np.interp(t, s.history[:, 0], s.history[:, col])
                lines.append(scale * y if scale else np.degrees(2 * np.arcsin(np.clip(y, 0.0, 1.0))))
            plot.data = (t, *lines)
        orient = snaps[0].status["orientation"]
        if self.plots[1].visible != orient:
            self.plots[1].visible = orient

    def _show_lesson(self, controller: int) -> None:
        if controller != self._lesson_for:
            self._lesson_for = controller
            info, (does, tries) = CONTROLLERS[controller], LESSONS[controller]
            self.lesson.content = f"**{controller}: {info.label}.** {does}  \n*Try:* {tries}"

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
        post, key = self.core.mailbox.post, c.key

        def act(value) -> None:
            if key == "arm":
                arm = int(value.split()[-1]) - 1
                post("select", arm)
                self._show_arm(arm)
            elif key == "mirror":
                post("mirror", bool(value))
            elif key == "controller":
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

    @contextlib.contextmanager
    def _quietly(self):
        """Set controls to show the lab's state without their callbacks posting it back as a change."""
        self._syncing = True
        try:
            yield
        finally:
            self._syncing = False

    def _show_arm(self, arm: int) -> None:
        """The selected arm's controller and gains on the GUI."""
        settings = self.arms[arm].settings
        with self._quietly():
            self.controller.value = CONTROLLER_CHOICES[settings.controller - 1]
            self.setting.value = settings.setting
        self._sync_gain_sliders(settings.controller, settings.setting)

    def _refuse(self, text: str) -> None:
        """One notice per refusal (the latest), cleared by the next accepted change or after PANEL_NOTICE_LIFETIME."""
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
        with self._quietly():
            for name, handle in self.gains.items():
                v = float(np.atleast_1d(getattr(g, name))[0])
                c = BY_KEY[name]
                handle.value = min(max(v, c.lo), c.hi)
            self.kqd_scale.value = 1.0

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
            if self._notice_time and time.monotonic() - self._notice_time > PANEL_NOTICE_LIFETIME:
                self._accepted()
            frame += 1
            self._stop.wait(max(0.0, 1.0 / self.scene_rate - (time.monotonic() - t0)))

    def update_scene(self, frame: int = 0) -> None:
        """Mirror one snapshot of the lab into the browser, in one batched message."""
        if self.sides:
            return self._update_sides(frame)
        snap = self.lab.snapshot()
        st = snap.status
        with self.server.atomic():
            self.scene.update(snap, trace=frame % 2 == 0)
            if frame % 6 == 0:
                self._draw_plots([snap])
            if frame % 10 == 0:
                warn = ""
                if st["rtf"] < 0.98 and not st["paused"]:
                    warn = f" **Running at {st['rtf']:.2f}x real time (the machine cannot keep up).**"
                self.status.content = (
                    f"t = {st['t']:.1f} s, real-time factor {st['rtf']:.2f}, saturated steps {st['saturated']}"
                    f"{', paused' if st['paused'] else ''}{', dragging' if st['dragging'] else ''}.{warn}"
                    + (f"  \n{st['notice']}" if st["notice"] else ""))
                self._show_lesson(st["controller"])
                self.record_file.value = _short_path(st["recording"])
                if self.record.value != self.lab.record:  # the lab stopped recording (e.g. the disk is full)
                    with self._quietly():
                        self.record.value = self.lab.record


    def _adapt_scene_rate(self, rtf: float, paused: bool) -> None:
        """Real time for the physics first: where the arms fall behind (a real-time factor below 0.97), the 3D view
        is sent less often, down to MIN_SIDE_SCENE_RATE (fewer messages for every browser, less rendering for the
        browsers); where they keep up (0.99), a step back up to SIDE_SCENE_RATE. Only a machine that stays behind
        at the lowest rate gets its clock slowed (SideBySide._keep_up)."""
        now = time.monotonic()
        if paused or now - self._rate_mark < RATE_CHECK:
            return
        self._rate_mark = now
        if rtf < 0.97:
            self.scene_rate = max(MIN_SIDE_SCENE_RATE, 0.7 * self.scene_rate)
        elif rtf >= 0.99:
            self.scene_rate = min(SIDE_SCENE_RATE, self.scene_rate + 2.0)

    def _update_sides(self, frame: int) -> None:
        snaps = [a.snapshot() for a in self.arms]
        st = snaps[0].status
        self._adapt_scene_rate(st["rtf"], st["paused"])
        with self.server.atomic():
            self.row.update(snaps, trace=frame % 4 == 0)
            for i, (scene, snap) in enumerate(zip(self.scenes, snaps)):
                text = arm_label(i, snap.status["controller"])
                if scene.label.text != text:
                    scene.label.text = text
            if frame % 4 == 0:
                self._draw_plots(snaps)
            if frame % 7 == 0:
                warn = ""
                if self.sides.slowed:
                    warn = f" **{self.sides.slowed}**"
                elif st["rtf"] < 0.98 and not st["paused"]:
                    warn = f" **Behind: the clock keeps {st['rtf']:.2f} of the speed asked for.**"
                speed = self.lab.settings.speed
                if abs(self.speed.value - speed) > 1e-9:  # the lab slowed (or restored) its clock: show it
                    with self._quietly():
                        self.speed.value = speed
                notice = next((s.status["notice"] for s in snaps if s.status["notice"]), None)
                view = "" if self.scene_rate >= SIDE_SCENE_RATE else \
                    f" 3D view at {self.scene_rate:.0f} Hz to keep the physics in real time."
                clock = (f"real-time factor {st['rtf']:.2f}" if not self.sides.slowed else
                         f"the clock slowed to {speed:.2f}x real time and kept at {st['rtf']:.2f} of that")
                self.status.content = (
                    f"t = {st['t']:.1f} s, {clock}, {len(snaps)} arms"
                    f"{', paused' if st['paused'] else ''}.{view}{warn}" + (f"  \n{notice}" if notice else ""))
                self._show_lesson(self.lab.settings.controller)
                rows = "\n".join(
                    f"| {i + 1} | {c} {CONTROLLERS[c].name} | {'-' if rms is None else f'{1000 * rms:.2f}'} |"
                    for i, c, rms in self.sides.leaderboard())
                self.leaderboard.content = ("**Leaderboard**: RMS hand error over the last whole task cycle\n\n"
                                            "| arm | controller | RMS [mm] |\n|---|---|---|\n" + rows)
                self.record_file.value = str(self.core.session_dir or "(not recording)")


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
    budget of the session's recordings; controllers: one arm per controller, side by side (None: one arm)."""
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
    if controllers:
        lab = SideBySide(robot, controllers, recordings, max_recording_gb=max_recording_gb)
    else:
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
