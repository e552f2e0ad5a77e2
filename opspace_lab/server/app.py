"""The browser lab's page: viser shows the arms and the GUI (built from controls.CONTROLS); every GUI callback only
posts a command to the lab's mailbox; a scene thread (mirror.Mirror, LabApp's base) mirrors the lab's snapshots into
the browser at the rate the lab's Pacing publishes, batched. The scene thread reads snapshots only."""

from __future__ import annotations

import threading
import time
from typing import Any

import viser

from ..live import commands as cmd
from ..live.lab import Lab
from ..model.dynamics import param_sets
from ._viser_compat import handle_uuid
from .controls import (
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
from .instructor import Instructor, Refusal, literal
from .mirror import PANEL_NOTICE_LIFETIME, Mirror
from .panel import INTRO, PANEL_CSS, add_control, expectation
from .plots import LivePlots
from .pointer import Pointer
from .scene import ArmRow
from .vote import ClassVote


class LabApp(Mirror):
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
        self.votes = ClassVote(server, self.gate, lab, self.course_card.order,  # Predict, the tally, the reveal
                               [handle_uuid(h) for c, h in self._handles if c.kind != "button"])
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
