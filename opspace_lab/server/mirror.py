"""The page's half of the browser lab that mirrors the lab into it: the scene thread (start, stop) draws each of the
lab's snapshots (the arms, the plots, the status, the controls whose value the lab changed itself) at the rate the
lab's Pacing publishes, batched in one message. It reads snapshots only (tests/test_house_rules.py); LabApp (app.py)
builds the page and wires the browsers, this class draws on it."""

from __future__ import annotations

import threading
import time
from typing import Any

from ..live.lab import Lab, LabSnapshot
from ._viser_compat import handle_uuid
from .controls import BY_KEY, NO_LESSON, arm_choice, controller_choice, with_options
from .instructor import escape_markdown
from .layout import camera
from .panel import REALISTIC, Handles, course_card, expectation, gain_label, leaderboard

PANEL_NOTICE_LIFETIME = 10.0  # [s] a refusal's or a clicked link's notice, or to the next accepted change


class Mirror(Handles):
    """What the scene thread draws on, set by LabApp: the lab, the viser server, the arms' row, the plots and the
    panel's markdown and controls."""

    lab: Lab
    server: Any
    row: Any  # scene.ArmRow
    plots: Any  # plots.LivePlots
    gate: Any  # gate.Gate (the arm menu's check follows the arms)
    votes: Any  # vote.ClassVote (each page's Predict or tally, as the lesson's step says)
    gains: dict[str, Any]
    status: Any
    notice: Any
    course_card: Any
    lesson_folder: Any
    leaderboard: Any
    lesson: Any
    expect: Any
    record_file: Any
    _stop: threading.Event
    _scene_thread: threading.Thread | None
    _notice_time: float
    _toasts: dict[int, tuple[Any, float]]
    _shown: dict[str, Any]
    _generation: int
    _arms_shown: tuple | None
    _plots_shown: tuple | None
    _lesson_order: float

    def _new_row(self, controllers) -> None:  # LabApp's
        raise NotImplementedError

    def clear_notice(self) -> None:  # LabApp's
        raise NotImplementedError

    @property
    def scenes(self):
        return self.row.arms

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
        shown = (snap.status.generation, tuple((s.t, s.status.controller, s.status.task, s.force.tobytes(),
                                                   s.twin_xpos is None, s.inertia is None, s.leak is None)
                                                  for s in snap.arms))  # (a physics view turned on, paused)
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
        self.votes.show(snap)
        card = course_card(st.course)
        if card != self.course_card.content:  # a lesson's step on every page; Back and Next under it
            self.course_card.content = card
            self.lesson_folder.order = self.course_card.order + 0.5 if card else self._lesson_order
        path = snap.arms[st.selected].status.recording  # its session folder and name (the log has all)
        shown = "/".join(path.split("/")[-2:]) if path else "(not recording)"
        self.record_file.value = shown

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
