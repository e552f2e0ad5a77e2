"""A browser's pointer on the arms' links (the gate has let the message through): a click selects the arm and
names the link; a drag pulls the link with a spring toward the pointer, at the view's scale (view_scale),
in the arm's own frame (each arm is drawn at its offset in the row). Only commands come out (the lab's mailbox).

A drag pulls at the arm's own scale (view_scale): the spring's end moves with the pointer as it would seen from the
one-arm view's distance, so that a drag of so many pixels pulls about as hard in the eight-arm view (a pixel
there is three times as many metres) as beside one arm; 50 x 30 px gives the lessons' 10-40 N at 300 N/m."""

from __future__ import annotations

import numpy as np

from ..live import commands as cmd

VIEW_DISTANCE = 1.25  # [m] the one-arm view's camera to the arm's links (layout.camera): there a drag is unscaled


def view_scale(camera_position, grab) -> float:
    """The factor from the pointer's displacement (at the grabbed point, seen from `camera_position`) to the
    spring's: VIEW_DISTANCE / distance, at most 1 (a closer view pulls as the pointer goes)."""
    d = float(np.linalg.norm(np.asarray(camera_position, float) - np.asarray(grab, float)))
    return VIEW_DISTANCE / d if np.isfinite(d) and d > VIEW_DISTANCE else 1.0


def scaled_pointer(grab, pointer, scale: float) -> tuple[float, float, float]:
    """Where the spring pulls: the grabbed point plus the pointer's displacement times `scale`."""
    g = np.asarray(grab, float)
    x, y, z = (float(v) for v in g + scale * (np.asarray(pointer, float) - g))
    return x, y, z


class Pointer:
    def __init__(self, lab, server, say, select):
        """say(text): the panel's notice (a click names the link); select(arm): the panel's selection (a click
        selects the arm it lands on)."""
        self.lab, self.server, self.say, self.select = lab, server, say, select
        self.row = None
        self.drags: dict[int, tuple] = {}  # client -> (arm, grab point, view scale) of its drag

    def wire(self, row) -> None:
        """Every link of `row` (scene.ArmRow) clickable and draggable; drags of an earlier row end here."""
        self.row = row
        self.drags.clear()
        for body, handle in row.links.items():
            self._clickable(handle, body)  # viser outlines a clickable link under the pointer
            self._draggable(handle, body)

    def forget(self, client_id: int) -> None:
        self.drags.pop(client_id, None)

    def _arm_of(self, event) -> int | None:
        """The arm of a link event: its batched mesh's instance (None: not one of the arms')."""
        i = event.instance_index
        return i if isinstance(i, int) and not isinstance(i, bool) and 0 <= i < len(self.row.arms) else None

    def _clickable(self, handle, body: str) -> None:
        @handle.on_click
        def _(event) -> None:
            arm = self._arm_of(event)
            if arm is None:
                return
            self.select(arm)
            robot = self.lab.robot  # a link is named by the joint that turns it (robots/<name>/robot.toml)
            motion = dict(zip(robot.joint_names, robot.joint_motion)).get(body)
            what = f"**{body}**, the link its {motion} joint turns" if motion else f"**{body}**"
            self.say(f"Arm {arm + 1}, {what}: press on it and drag to push the arm (a spring pulls it along).")

    def _draggable(self, handle, body: str) -> None:
        @handle.on_drag
        async def _(event) -> None:  # async: viser keeps the phases of one drag in order
            if event.phase == "start":
                arm = self._arm_of(event)
                if arm is None:
                    return
                client = self.server.get_clients().get(event.client_id)  # the pull at the arm's own scale
                scale = view_scale(client.camera.position, event.start_position) if client is not None else 1.0
                self.drags[event.client_id] = arm, event.start_position, scale
                offset = self.row.arms[arm].offset  # scene positions -> the arm's own (each stands at its offset)
                end = scaled_pointer(event.start_position, event.end_position, scale)
                self.lab.post(cmd.DragStart(event.client_id, body, tuple(np.array(event.start_position) - offset),
                                            tuple(np.array(end) - offset), arm))
            elif event.client_id not in self.drags:
                return
            elif event.phase == "update":
                arm, start, scale = self.drags[event.client_id]
                end = scaled_pointer(start, event.end_position, scale)
                self.lab.post(cmd.DragUpdate(event.client_id, tuple(np.array(end) - self.row.arms[arm].offset)))
            else:
                self.drags.pop(event.client_id, None)
                self.lab.post(cmd.DragEnd(event.client_id))
