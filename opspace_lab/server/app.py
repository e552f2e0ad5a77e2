"""`opspace-lab serve`: the browser lab. viser shows the arm and the GUI; every GUI callback only posts to the
lab's mailbox; a scene thread mirrors the lab's snapshots into the browser at SCENE_RATE, batched."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np
import viser
import viser.uplot

from ..control.catalog import CONTROLLERS
from ..control.tasks import TASKS
from ..model.dynamics import param_sets
from ..model.robot import Robot, load_robot
from ..plant.presets import PRESETS
from .lab import LiveLab
from .scene import ArmScene

SCENE_RATE = 30.0  # [Hz]
TASK_CHOICES = list(TASKS) + ["hold"]
CONTROL_RATES = ("1080", "540", "360", "270", "216", "180", "120")
CONTROLLER_CHOICES = [f"{i.number}: {i.label}" for i in CONTROLLERS.values()]
# The sliders: name -> (min, max, step). A value outside is refused with a notice (a client can send anything).
GAIN_RANGES = {"Kp": (0.0, 200.0, 0.5), "Kd": (0.0, 50.0, 0.1), "Ko": (0.0, 2000.0, 5.0), "Ka": (0.0, 100.0, 0.5),
               "alpha": (0.0, 50.0, 0.1)}
KNOB_RANGES = {"model_error": (0.0, 1.0), "payload": (0.0, 5.0), "sensor_noise": (0.0, 0.01)}


def controller_number(choice: str) -> int:
    return int(str(choice).split(":", 1)[0])


class LabApp:
    """The viser server around a LiveLab: scene, GUI, drag-to-perturb."""

    def __init__(self, lab: LiveLab, server: viser.ViserServer, models: tuple[str, ...] = ()):
        """models: parameter files (e.g. from `identify fit`) offered in the model menu beside the robot's sets."""
        self.lab, self.server, self.robot = lab, server, lab.robot
        self.models = tuple(str(m) for m in models)
        self._stop = threading.Event()
        self._scene_thread: threading.Thread | None = None
        self.scene = ArmScene(server, lab.runner.sim)
        for body, handle in self.scene.links.items():
            self._make_draggable(handle, body)
        self._build_gui()
        server.on_client_disconnect(lambda client: lab.mailbox.post("client_gone", client.client_id))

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
        gui, post, lab = self.server.gui, self.lab.mailbox.post, self.lab
        gui.configure_theme(control_width="large")
        gui.add_markdown("**opspace-lab**: Nakanishi et al. (IJRR 2008) on the Sarcos Master Arm. "
                         "Drag any link to push the arm.")
        self.status = gui.add_markdown("starting ...")
        self.notice = gui.add_markdown("")
        with gui.add_folder("Run"):
            self.controller = gui.add_dropdown("Controller", CONTROLLER_CHOICES,
                                               initial_value=CONTROLLER_CHOICES[lab.settings.controller - 1])
            self.task = gui.add_dropdown("Task", TASK_CHOICES, initial_value=lab.settings.task)
            self.setting = gui.add_dropdown("Gain setting", ["high", "low"], initial_value="high")
            self.speed = gui.add_slider("Speed (x real time)", 0.1, 1.0, 0.05, 1.0)
            row = self.run_buttons = gui.add_button_group("Sim", ["Pause", "Resume", "Reset"])
            self.push = gui.add_button("Push the elbow (10 N, 0.5 s)")
        with gui.add_folder("Gains"):
            self.gains = {name: gui.add_slider(name, lo, hi, step, 0.0) for name, (lo, hi, step) in GAIN_RANGES.items()}
            self.kqd_scale = gui.add_slider("Kqd x (null-space damping)", 0.0, 5.0, 0.05, 1.0)
            self.drag_k = gui.add_slider("Drag stiffness [N/m]", 10.0, 2000.0, 10.0, lab.settings.drag_stiffness)
        with gui.add_folder("Model and plant"):
            self.preset = gui.add_dropdown("Preset", list(PRESETS), initial_value="ideal")
            self.model = gui.add_dropdown("Controller's model",
                                          ["preset's"] + list(param_sets(self.robot)) + list(self.models),
                                          initial_value="preset's")
            self.rate = gui.add_dropdown("Control rate [Hz]", CONTROL_RATES, initial_value="1080")
            self.knobs = {k: gui.add_number(k, 0.0, min=lo, max=hi, step=(hi - lo) / 1000)
                          for k, (lo, hi) in KNOB_RANGES.items()}
        with gui.add_folder("Recording"):
            self.record = gui.add_checkbox("Record (rerun .rrd)", lab.record)
            self.record_file = gui.add_text("File", str(lab.recording_path or ""), disabled=True)
        self.plot = gui.add_uplot(
            data=(np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2)),
            series=(viser.uplot.Series(label="t [s]"),
                    viser.uplot.Series(label="|e_p| [mm]", stroke="#d62728", width=1.5),
                    viser.uplot.Series(label="|e_o| x1000", stroke="#1f77b4", width=1.5),
                    viser.uplot.Series(label="elbow [mm]", stroke="#2ca02c", width=1.5)),
            scales={"x": viser.uplot.Scale(time=False, auto=True), "y": viser.uplot.Scale(auto=True)},
            title="errors and elbow displacement", aspect=1.6)
        self._sync_gain_sliders()

        @self.controller.on_update
        def _(event) -> None:
            try:
                number = controller_number(self.controller.value)
            except ValueError:
                return self._refuse(f"unknown controller {self.controller.value!r}")
            if number not in CONTROLLERS:
                return self._refuse(f"unknown controller {number}")
            post("controller", number)
            self._sync_gain_sliders(number)

        @self.task.on_update
        def _(event) -> None:
            if self.task.value not in TASK_CHOICES:
                return self._refuse(f"unknown task {self.task.value!r}; allowed: {', '.join(TASK_CHOICES)}")
            post("task", self.task.value)
            self._sync_gain_sliders()

        @self.setting.on_update
        def _(event) -> None:
            if self.setting.value not in ("high", "low"):
                return self._refuse(f"unknown gain setting {self.setting.value!r}")
            post("setting", self.setting.value)
            self._sync_gain_sliders(setting=self.setting.value)

        @self.speed.on_update
        def _(event) -> None:
            v = self._number(self.speed, 0.1, 1.0, "speed")
            if v is not None:
                post("speed", v)

        @row.on_click
        def _(event) -> None:
            if row.value == "Reset":
                post("reset")
            else:
                post("pause", row.value == "Pause")

        @self.push.on_click
        def _(event) -> None:
            post("push")

        for name, handle in self.gains.items():
            self._on_gain(name, handle)

        @self.kqd_scale.on_update
        def _(event) -> None:
            v = self._number(self.kqd_scale, 0.0, 5.0, "Kqd x")
            if v is not None and not self._syncing:
                post("gain", "Kqd_scale", v)

        @self.drag_k.on_update
        def _(event) -> None:
            v = self._number(self.drag_k, 10.0, 2000.0, "drag stiffness")
            if v is not None:
                post("drag_stiffness", v)

        @self.preset.on_update
        def _(event) -> None:
            if self.preset.value not in PRESETS:
                return self._refuse(f"unknown preset {self.preset.value!r}")
            post("preset", self.preset.value)

        @self.model.on_update
        def _(event) -> None:
            post("params", self.model.value)

        @self.rate.on_update
        def _(event) -> None:
            if self.rate.value not in CONTROL_RATES:
                return self._refuse(f"control rate {self.rate.value!r} Hz; allowed: {', '.join(CONTROL_RATES)}")
            post("knob", "control_rate", float(self.rate.value))

        for name, handle in self.knobs.items():
            self._on_knob(name, handle)

        @self.record.on_update
        def _(event) -> None:
            post("record", bool(self.record.value))

    _syncing = False

    def _on_gain(self, name, handle) -> None:
        lo, hi, _ = GAIN_RANGES[name]

        @handle.on_update
        def _(event) -> None:
            v = self._number(handle, lo, hi, name)
            if v is not None and not self._syncing:
                self.lab.mailbox.post("gain", name, v)

    def _on_knob(self, name, handle) -> None:
        lo, hi = KNOB_RANGES[name]

        @handle.on_update
        def _(event) -> None:
            v = self._number(handle, lo, hi, name)
            if v is not None:
                self.lab.mailbox.post("knob", name, v)

    def _number(self, handle, lo: float, hi: float, name: str):
        """The handle's value if it is a finite number in [lo, hi]; otherwise refused with a notice and reverted."""
        try:
            v = float(handle.value)
        except (TypeError, ValueError):
            v = float("nan")
        if not np.isfinite(v) or not lo <= v <= hi:
            self._refuse(f"{name} = {handle.value!r} refused: allowed {lo:g} to {hi:g}")
            last = getattr(handle, "_lab_last", None)
            if last is not None:
                self._syncing = True
                handle.value = last
                self._syncing = False
            return None
        handle._lab_last = v
        return v

    def _refuse(self, text: str) -> None:
        self.notice.content = f"**Refused:** {text}"
        self.lab.messages.append(f"refused: {text}")

    def _sync_gain_sliders(self, number: int | None = None, setting: str | None = None) -> None:
        """Show the paper's gains of the (new) controller on the sliders; a switch starts from them."""
        from ..control.gains import paper_gains

        number = number or self.lab.settings.controller
        g = paper_gains(number, setting or self.lab.settings.setting, self.robot)
        self._syncing = True
        try:
            for name, handle in self.gains.items():
                v = float(np.atleast_1d(getattr(g, name))[0])
                lo, hi, _ = GAIN_RANGES[name]
                handle.value = min(max(v, lo), hi)
                handle._lab_last = handle.value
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


def bind_warning(host: str) -> str | None:
    """The warning printed when the lab listens beyond this machine."""
    if host in ("127.0.0.1", "localhost", "::1"):
        return None
    return f"WARNING: serving on {host}: anyone who can reach this machine on the network can control the arm."


def serve(host: str = "127.0.0.1", port: int = 8080, recordings: str | Path | None = "recordings",
          robot: Robot | None = None, block: bool = True, models=()):
    """Start the lab; returns (app, lab, server) if not `block`, else runs until SIGINT / SIGTERM. models: extra
    parameter files for the model menu (checked here, so that a bad file is an error before the server starts)."""
    import signal

    from ..model.params import load_params

    robot = robot or load_robot()
    for path in models:
        load_params(path, robot.joint_names)
    warning = bind_warning(host)
    if warning:
        print(warning, flush=True)
    lab = LiveLab(robot, recordings)
    server = viser.ViserServer(host=host, port=port, verbose=False)
    app = LabApp(lab, server, models)
    lab.start()
    app.start()
    shown = "localhost" if host in ("127.0.0.1", "0.0.0.0", "::") else host
    print(f"opspace-lab serving at http://{shown}:{server.get_port()}  (bound to {host}; Ctrl-C to stop)", flush=True)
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
    if lab.recording_path:
        print(f"last recording: {lab.recording_path}")
