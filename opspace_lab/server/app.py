"""The browser lab's page: viser shows the arms and the GUI (built from controls.CONTROLS); every GUI callback only
posts a command to the lab's mailbox; a scene thread mirrors the lab's snapshots into the browser at the rate the
lab's Pacing publishes, batched. The scene thread reads snapshots only."""

from __future__ import annotations

import threading
import time
from typing import Any

import viser

from ..live import commands as cmd
from ..live.lab import Lab, LabSnapshot
from ..model.dynamics import param_sets
from ._viser_compat import handle_uuid
from .controls import (
    BY_KEY,
    CONTROLS,
    GAINS,
    NO_LESSON,
    Control,
    arm_choice,
    arm_of_choice,
    controller_choice,
    controller_choices,
    with_options,
)
from .gate import Gate, remote_address
from .instructor import Instructor, Refusal, escape_markdown, literal
from .layout import camera
from .panel import INTRO, PANEL_CSS, REALISTIC, Handles, add_control, course_card, expectation, gain_label, leaderboard
from .plots import LivePlots
from .pointer import Pointer
from .scene import ArmRow

PANEL_NOTICE_LIFETIME = 10.0  # [s] a refusal's or a clicked link's notice, or to the next accepted change
class LabApp(Handles):
    """The viser server around a Lab: scene, GUI, drag-to-perturb, and the gate every incoming message passes.
    Each control's handle is the attribute its row's key names (`self.arm`, `self.Kp`, ...: _folder); those the
    app reads itself are declared in panel.Handles."""

    def __init__(self, lab: Lab, server: viser.ViserServer, models: tuple[str, ...] = (), token: str | None = None,
                 door=None, watch_urls=()):
        """models: parameter files (e.g. from `identify fit`) offered in the model menu beside the robot's sets;
        token: the instructor token (None: every browser drives); door: the door.Door the server was opened
        through (its judge becomes the gate); watch_urls: the URLs a class opens (Students connect)."""
        self.lab, self.server = lab, server
        self.models = tuple(str(m) for m in models)
        self._stop = threading.Event()
        self._scene_thread: threading.Thread | None = None
        self._notice_time = 0.0
        self._judging: int | None = None  # the client whose message the gate judges now (_judge)
        self._toasts: dict[int, tuple[Refusal, float]] = {}  # client -> (its refusal, when)
        self.pointer = Pointer(lab, server, self._say, self._select)  # a click selects an arm, a drag pulls a link
        self._shown: dict[str, Any] = {}  # what the panel last showed of the lab's state (the controls it changes)
        self._sim = lab.arms[0].runner.sim  # the arm's geometry (every arm's is the same)
        self._new_row([a.settings.controller for a in lab.arms])
        self._generation = lab.generation
        self._arms_shown: tuple | None = None
        self._plots_shown: tuple | None = None  # what the arms' scene and the plots last showed (update_scene)
        self._build_gui()
        self._lesson_order = self.lesson_folder.order
        self.gate = Gate({handle_uuid(h): (c, h) for c, h in self._handles}, {h.name for h in self.row.links.values()},
                         self._refuse, token, getattr(door, "tally", None), address_of=remote_address(server))
        if door is not None:  # door.Door: from now on it admits what the gate allows (until then: nothing)
            door.judge, door.exempt = self._judge, lambda cid: cid in self.gate.drivers  # a driver: no budget
        self.instructor = Instructor(self.gate, watch_urls, self.pointer)  # each page's token field, Students connect
        server.on_client_connect(self._client_connected)
        server.on_client_disconnect(self._client_gone)

    # -- browsers -----------------------------------------------------------------------------------------------
    def _client_connected(self, client) -> None:  # the door checked its Host and Origin at the handshake
        self.lab.post(cmd.ClientJoined())
        self.instructor.joined(client, self.expect.order - 0.5)  # its token folder under the demo's controls

    def _judge(self, client_id, message) -> bool:
        """The gate's judgement of one message, noting whose it is (a refusal goes to that page: _refuse)."""
        self._judging = client_id
        try:
            return self.gate.allows(client_id, message)
        finally:
            self._judging = None

    def _client_gone(self, client) -> None:
        self.pointer.forget(client.client_id)
        self._toasts.pop(client.client_id, None)
        self.instructor.left(client.client_id)
        self.lab.post(cmd.ClientGone(client.client_id))

    def _new_row(self, controllers) -> None:
        """The arms' row (every arm's links as batched meshes, one instance per arm), its links under the pointer."""
        self.row = ArmRow(self.server, [self._sim] * len(controllers), controllers)
        self.pointer.wire(self.row)

    @property
    def scenes(self):
        return self.row.arms

    def _say(self, text: str) -> None:
        self.notice.content, self._notice_time = text, time.monotonic()

    # -- GUI ----------------------------------------------------------------------------------------------------
    def _build_gui(self) -> None:
        gui, lab, n = self.server.gui, self.lab, len(self.lab.arms)
        gui.configure_theme(control_width="large")
        gui.add_html(PANEL_CSS)  # one screen at 1366x768: the status, the plots, then the demo's controls (Run)
        self.status = gui.add_markdown("starting ...")
        self.notice = gui.add_markdown("")
        self.course_card = gui.add_markdown("")  # a lesson's step, on every page (panel.course_card)
        first = lab.arms[0].settings
        self._initial: dict[str, Any] = {"controller": controller_choice(first.controller), "task": first.task,
                         "setting": first.setting, "preset": first.preset, "drag_k": first.drag_stiffness,
                         "record": lab.arms[0].recording.on,
                         "course": lab.course.status().lesson if lab.course else NO_LESSON}
        options = {"arm": [arm_choice(i) for i in range(n)], "controller": (*controller_choices(), *lab.laws.tags),
                   "model": ("preset's", *param_sets(lab.robot), *self.models), "course": (NO_LESSON, *lab.syllabus)}
        self._handles: list[tuple[Control, Any]] = []
        folders: dict[str, list[Control]] = {}
        for c in CONTROLS:
            folders.setdefault(c.folder, []).append(with_options(c, options[c.key]) if c.key in options else c)
        lesson = folders.pop("Lesson")
        if lab.course is not None:  # serve --lesson: the step's card and its Back / Next above the plots
            self._folder("Lesson", lesson, True)
        self.plots = LivePlots(gui, n, [a.settings.controller for a in lab.arms])
        for folder, controls in folders.items():
            self._folder(folder, controls, folder in ("Run", "Recording"))  # the plots and the demo in view
        if lab.course is None:  # a lesson menu at the end (a lesson chosen there moves it up: show_status)
            self._folder("Lesson", lesson, False)
        self.arm.visible = self.mirror.visible = n > 1  # with one arm there is nothing to choose
        self.gains = {name: getattr(self, name) for name in GAINS}
        for c, handle in self._handles:
            self._on_accept(c, handle)

    def _folder(self, folder: str, controls, expand: bool) -> None:
        gui = self.server.gui
        with gui.add_folder(folder, expand_by_default=expand) as box:
            if folder == "Lesson":
                self.lesson_folder = box
            for c in controls:
                handle = add_control(gui, c, self._initial.get(c.key, c.initial))
                if hasattr(self, c.key):  # a row's key names its handle on the app: never one already there
                    raise ValueError(f"control key {c.key!r} is taken on LabApp; choose another")
                setattr(self, c.key, handle)
                self._handles.append((c, handle))
                if c.key == "record":
                    self.record_file = gui.add_text("File", "", disabled=True)
        if folder == "Run":  # below the demo's controls: what to expect, the leaderboard, the lesson
            self.expect = gui.add_markdown(expectation(self._initial["preset"]))
            self.leaderboard = gui.add_html("")
            self.lesson = gui.add_markdown("")
            gui.add_markdown(INTRO)

    def _on_accept(self, c: Control, handle) -> None:
        """An accepted value posts the row's command (the gate has checked the value already). A value the server
        set itself (event.client_id None: the panel showing the lab's state) posts nothing."""

        def accepted(event) -> None:
            if event.client_id is None:
                return
            self.clear_notice()
            self.lab.post(c.command(handle.value, self.selected_arm()))

        (handle.on_click if c.kind in ("button", "buttons") else handle.on_update)(accepted)

    def selected_arm(self) -> int:
        """The panel's selected arm, as its menu shows it now: the index a command for one arm names."""
        return arm_of_choice(self.arm.value)

    def _select(self, arm: int) -> None:
        """Select an arm from the page (a click on its link): the menu shows it at once, the lab's status next."""
        self.arm.value = arm_choice(arm)
        self.lab.post(cmd.SelectArm(arm))

    def clear_notice(self) -> None:
        if self._notice_time:
            self.notice.content, self._notice_time = "", 0.0

    def _refuse(self, text: str) -> None:
        """One notice per refusal (the latest), cleared by the next accepted change or after PANEL_NOTICE_LIFETIME;
        a watcher's on its own page only: in its top line and as a note over its view, for as long (instructor)."""
        client = self._judging
        mine = self.instructor.fields.get(client) if client is not None else None
        if client is not None and mine is not None and mine[1].visible:  # a page that watches (Drive still shown)
            old = self._toasts.pop(client, None)
            if old is not None:
                old[0].remove()
            self._toasts[client] = (self.instructor.refused(
                client, self.server.get_clients().get(client), text, PANEL_NOTICE_LIFETIME), time.monotonic())
            return
        self._say(f"**Refused:** {literal(text)}")  # it may echo a client's value: shown as text

    # -- the scene thread ---------------------------------------------------------------------------------------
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
            watched = bool(self.server.get_clients())
            snap = self.lab.fresh_snapshot() if watched else self.lab.snapshot()
            try:
                self.update_scene(snap, frame, watched)
            except Exception as err:  # a glitch in drawing must never stop the lab
                self.notice.content = f"scene update failed: {type(err).__name__}: {err}"
            if self._notice_time and time.monotonic() - self._notice_time > PANEL_NOTICE_LIFETIME:
                self.clear_notice()
            for client, (toast, at) in list(self._toasts.items()):  # a watcher's refusal: its line back to
                if time.monotonic() - at > PANEL_NOTICE_LIFETIME:  # "watching" (instructor.Refusal)
                    self._toasts.pop(client, None)
                    toast.remove()
            frame += 1
            self._stop.wait(max(0.0, 1.0 / snap.status.scene_rate - (time.monotonic() - t0)))

    def update_scene(self, snap: LabSnapshot, frame: int = 0, watched: bool = True) -> None:
        """Mirror one snapshot of the lab into the browser, in one batched message. The arms and the plots are
        sent only when they changed (a paused lab sends neither: each message costs every page a frame, and a
        page without a GPU seconds of it), and only while a page is connected (`watched`: the next page's first
        frame comes 1 / scene_rate after it joins); the status and the controls at about 5 Hz."""
        every = max(1, round(snap.status.scene_rate / 5))  # the panel at about 5 Hz
        shown = (snap.status.generation, tuple((s.t, s.status.controller, s.status.task,
                                                   s.force.tobytes()) for s in snap.arms))
        with self.server.atomic():
            if snap.status.generation != self._generation:
                self.rearm(snap)
            if watched and shown != self._arms_shown:
                trace = frame % 2 == 0
                self.row.update(snap.arms, trace=trace)  # the links, each arm's nodes and its label
                if trace:  # the trace drawn to this pose too: nothing left to send until the arms change
                    self._arms_shown = shown
            if frame % every == 0:
                if watched and shown != self._plots_shown:
                    self.plots.draw(snap.arms)
                    self._plots_shown = shown
                self.show_status(snap)

    def rearm(self, snap: LabSnapshot) -> None:
        """The lab's arms were set anew (a lesson's step): the arms' row, the arm menu (and the gate's check of it)
        for them, every page's camera framing them if their number changed; the plots follow from their names
        (plots.name)."""
        n, self._generation = len(snap.arms), snap.status.generation
        if n != len(self.scenes):
            position, look_at = camera(n)
            for client in self.server.get_clients().values():
                client.camera.position, client.camera.look_at = position, look_at  # (a new page: ArmRow)
        self.row.remove()
        self._new_row([s.status.controller for s in snap.arms])
        choices = [arm_choice(i) for i in range(n)]
        self.arm.options = choices
        self.gate.controls[handle_uuid(self.arm)] = (with_options(BY_KEY["arm"], choices), self.arm)
        self.arm.visible = self.mirror.visible = n > 1
        self._shown = {}  # every control shows the new arms' state

    def show_status(self, snap: LabSnapshot) -> None:
        """The status, the lesson, the leaderboard, and the controls whose values the lab changed itself."""
        st = snap.status
        notice = st.notice
        self.status.content = st.text + (f"  \n{escape_markdown(notice)}" if notice else "")
        self._show(snap)
        self.leaderboard.content = leaderboard(st.leaderboard)
        card = course_card(st.course)
        if card != self.course_card.content:  # a lesson's step on every page; Back and Next under it
            self.course_card.content = card
            self.lesson_folder.order = self.course_card.order + 0.5 if card else self._lesson_order
        path = snap.arms[st.selected].status.recording  # its session folder and name (the log has all)
        shown = "/".join(path.split("/")[-2:]) if path else "(not recording)"
        self.record_file.value = shown  # type: ignore[misc]  # viser's GuiTextProps re-declares value read-only

    def _show(self, snap: LabSnapshot) -> None:
        """Set a control where the lab's state changed (a selection, a switch, a slowed clock, a recording that
        stopped): each compared with what the panel last showed, so a user's own change is never fought."""
        st = snap.status
        arm = snap.arms[st.selected].status
        now = {"arm": arm_choice(st.selected), "controller": controller_choice(arm.controller),
               "setting": arm.setting, "task": arm.task, "preset": arm.preset, "speed": st.speed,
               "record": st.recording,
               "course": st.course.lesson if st.course else NO_LESSON}
        key = (st.selected, arm.controller, arm.setting, arm.task, arm.runs)
        for name, value in now.items():
            if self._shown.get(name) != value:
                getattr(self, name).value = value
        if self._shown.get("gains") != key:  # the selected arm's gains, once per switch
            for name, handle in self.gains.items():
                c = BY_KEY[name]
                handle.value = min(max(arm.gains[name], c.lo), c.hi)
            self.kqd_scale.value = arm.gains["Kqd_scale"]
            self.lesson.content = arm.lesson  # the controller's, or an own law's (laws.LawTable.lesson)
            for name, handle in self.gains.items():  # the units of the selected controller's gains
                handle.label = gain_label(name, arm.controller)
            self.expect.content, self.realistic.visible = expectation(arm.preset), arm.preset != REALISTIC
            self.plots.name(snap.arms)
        self._shown = dict(now, gains=key)
